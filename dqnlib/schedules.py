"""Schedules: pure functions of the step, `schedule(step) -> float`, as frozen dataclasses.

Each has `to_dict()`; `schedule_from_dict(d)` rebuilds one from such a dict (for config files).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Schedule(Protocol):
    """Anything callable as schedule(step) -> float."""

    def __call__(self, step: int) -> float: ...


def _finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class Constant:
    """Always `value`.

    Args:
        value: The value (finite).

    Raises:
        ValueError: If ``value`` is not a finite number.
    """

    value: float

    def __post_init__(self) -> None:
        _finite("value", self.value)

    def __call__(self, step: int) -> float:
        return float(self.value)

    def to_dict(self) -> dict[str, Any]:
        """The dict ``schedule_from_dict`` rebuilds it from."""
        return {"type": "constant", "value": self.value}


@dataclass(frozen=True)
class Linear:
    """`start` until step `begin`, then linear to `end` at step begin + duration, then `end`.

    Args:
        start: The value until step ``begin``.
        end: The value from step ``begin + duration`` on.
        duration: Steps of the linear part (an int > 0).
        begin: The step the decay starts at (an int >= 0); default 0.

    Raises:
        ValueError: If a value is not finite, or ``duration``/``begin`` is out of range.
    """

    start: float
    end: float
    duration: int
    begin: int = 0

    def __post_init__(self) -> None:
        _finite("start", self.start)
        _finite("end", self.end)
        if isinstance(self.duration, bool) or not isinstance(self.duration, int):
            raise ValueError(f"duration must be an int, got {self.duration!r}")
        if self.duration <= 0:
            raise ValueError(f"duration must be > 0, got {self.duration!r}")
        if isinstance(self.begin, bool) or not isinstance(self.begin, int) or self.begin < 0:
            raise ValueError(f"begin must be an int >= 0, got {self.begin!r}")

    def __call__(self, step: int) -> float:
        fraction = min(max(step - self.begin, 0) / self.duration, 1.0)
        return float(self.start + fraction * (self.end - self.start))

    def to_dict(self) -> dict[str, Any]:
        """The dict ``schedule_from_dict`` rebuilds it from."""
        return {
            "type": "linear",
            "start": self.start,
            "end": self.end,
            "duration": self.duration,
            "begin": self.begin,
        }


@dataclass(frozen=True)
class Exponential:
    """max(end, start * decay**step): geometric decay from `start` down to the floor `end`.

    Args:
        start: The value at step 0.
        end: The floor (<= ``start``).
        decay: The factor per step, in (0, 1].

    Raises:
        ValueError: If a value is not finite, ``decay`` is outside (0, 1] or ``end`` > ``start``.
    """

    start: float
    end: float
    decay: float

    def __post_init__(self) -> None:
        _finite("start", self.start)
        _finite("end", self.end)
        _finite("decay", self.decay)
        if not 0.0 < self.decay <= 1.0:
            raise ValueError(f"decay must be in (0, 1], got {self.decay!r}")
        if self.end > self.start:
            raise ValueError(f"end (the floor) must be <= start, got end={self.end!r}")

    def __call__(self, step: int) -> float:
        return float(max(self.end, self.start * self.decay ** max(step, 0)))

    def to_dict(self) -> dict[str, Any]:
        """The dict ``schedule_from_dict`` rebuilds it from."""
        return {"type": "exponential", "start": self.start, "end": self.end, "decay": self.decay}


@dataclass(frozen=True)
class Piecewise:
    """Linear interpolation through (step, value) points; constant before the first and after
    the last point. Steps must be strictly increasing.

    Args:
        points: ``(step, value)`` pairs (int steps, finite values), by strictly increasing step; at
            least one.

    Raises:
        ValueError: If ``points`` is empty, unsorted or holds a non-int step or non-finite value.
    """

    points: Sequence[tuple[int, float]]

    def __post_init__(self) -> None:
        points = tuple((step, value) for step, value in self.points)
        if not points:
            raise ValueError("points must hold at least one (step, value) pair")
        for step, value in points:
            if isinstance(step, bool) or not isinstance(step, int):
                raise ValueError(f"points steps must be ints, got {step!r}")
            _finite("points value", value)
        steps = [step for step, _ in points]
        if any(b <= a for a, b in itertools.pairwise(steps)):
            raise ValueError(f"points must be sorted by strictly increasing step, got {steps}")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "_steps", steps)

    def __call__(self, step: int) -> float:
        i = bisect.bisect_right(self._steps, step)
        if i == 0:
            return float(self.points[0][1])
        if i == len(self.points):
            return float(self.points[-1][1])
        (s0, v0), (s1, v1) = self.points[i - 1], self.points[i]
        return float(v0 + (step - s0) / (s1 - s0) * (v1 - v0))

    def to_dict(self) -> dict[str, Any]:
        """The dict ``schedule_from_dict`` rebuilds it from."""
        return {"type": "piecewise", "points": [[step, value] for step, value in self.points]}


@dataclass(frozen=True)
class Floor:
    """max(floor, schedule(step)).

    Args:
        schedule: The schedule floored.
        floor: The smallest value returned.

    Raises:
        TypeError: If ``schedule`` is not callable.
        ValueError: If ``floor`` is not finite.
    """

    schedule: Schedule
    floor: float

    def __post_init__(self) -> None:
        if not callable(self.schedule):
            raise TypeError(f"schedule must be callable as schedule(step), got {self.schedule!r}")
        _finite("floor", self.floor)

    def __call__(self, step: int) -> float:
        return float(max(self.floor, self.schedule(step)))

    def to_dict(self) -> dict[str, Any]:
        """The dict ``schedule_from_dict`` rebuilds it from (the inner schedule's nested)."""
        inner = getattr(self.schedule, "to_dict", None)
        if inner is None:
            raise TypeError(f"schedule {self.schedule!r} has no to_dict()")
        return {"type": "floor", "schedule": inner(), "floor": self.floor}


_TYPES: dict[str, type] = {
    "constant": Constant,
    "linear": Linear,
    "exponential": Exponential,
    "piecewise": Piecewise,
    "floor": Floor,
}


def schedule_from_dict(d: Mapping[str, Any]) -> Schedule:
    """Build a schedule from a dict such as {"type": "linear", "start": 1.0, "end": 0.05, ...}.

    Args:
        d: A mapping with ``type`` (constant, linear, exponential, piecewise or floor) and the
            type's fields (a floor's ``schedule`` a nested dict).

    Returns:
        The schedule.

    Raises:
        ValueError: If ``type`` is missing or unknown, a key is unknown, or a field is invalid.
    """
    if not isinstance(d, Mapping) or "type" not in d:
        raise ValueError(f"schedule dict must be a mapping with a 'type' key, got {d!r}")
    kind = d["type"]
    cls = _TYPES.get(kind)
    if cls is None:
        raise ValueError(f"schedule type must be one of {sorted(_TYPES)}, got {kind!r}")
    kwargs = {key: value for key, value in d.items() if key != "type"}
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise ValueError(
            f"unknown keys {unknown} for schedule type {kind!r}; allowed: {sorted(names)}"
        )
    if cls is Floor and "schedule" in kwargs:
        kwargs["schedule"] = schedule_from_dict(kwargs["schedule"])
    try:
        return cls(**kwargs)
    except TypeError as error:
        raise ValueError(f"schedule type {kind!r}: {error}") from None
