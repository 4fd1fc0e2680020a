"""A partition of the thesis' partitioned memory, and the built-in routes into one."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from dqnlib.replay.samplers import Sampler
from dqnlib.replay.storage import Storage

Route = Callable[[Mapping[str, np.ndarray]], np.ndarray]


def route_terminated(transitions: Mapping[str, np.ndarray]) -> np.ndarray:
    """Predicate: the n-step transition reached a terminal state (the thesis' failures).

    Args:
        transitions: The n-step transitions (their ``terminated`` is read).

    Returns:
        ``[t]`` bool.
    """
    return np.asarray(transitions["terminated"], dtype=bool)


def route_none(transitions: Mapping[str, np.ndarray]) -> np.ndarray:
    """Predicate that takes nothing: a partition filled otherwise (a dataset's, at the start).

    Args:
        transitions: The n-step transitions.

    Returns:
        ``[t]`` bool, all False.
    """
    return np.zeros(len(transitions["reward"]), dtype=bool)


def route_flag(name: str) -> Route:
    """Predicate on a per-step flag given to ``add(flags=...)``, OR-ed over the n-step window
    (e.g. ``route_flag("life_lost")`` for the thesis' death partition).

    Args:
        name: The flag's name.

    Returns:
        A route; it raises ValueError on transitions without that flag.
    """

    def route(transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        if name not in transitions:
            raise ValueError(f"route_flag: no flag {name!r} was given to add(flags=...)")
        return np.asarray(transitions[name], dtype=bool)

    route.__name__ = f"route_flag_{name}"
    return route


@dataclass(frozen=True)
class Partition:
    """A small memory of `capacity` transitions contributing `share` items to every batch.

    share: an int count, or a float fraction of batch_size (rounded down). A transition goes
    here when `route(transitions)` (a bool array over the n-step transitions) is true for it or
    its per-env key equals `key`. sampler: None, or a `Sampler` that declares `uniform`, for uniform
    (drawn together with the other uniform parts in one vectorised draw from the memory's
    shared generator, so that sampler's own generator is not used), or any other `Sampler`
    (e.g. prioritized). storage: an
    empty `Storage` of `capacity` (e.g. a `FrameStorage`), or None for an `ArrayStorage` like
    main's (required when main's storage is not an `ArrayStorage`).

    Args:
        name: A non-empty name other than "main".
        capacity: Transitions held (an int > 0).
        share: Items per batch: an int count (>= 0) or a float fraction of batch_size in [0, 1].
        route: A predicate over the n-step transitions (bool array); None: only ``key`` routes here.
        key: The per-env key that routes here; None: only ``route`` does. Give at least one of the
            two.
        sampler: The partition's sampler; None: uniform, in the shared draw.
        storage: An empty ``Storage`` of ``capacity``; None: an ``ArrayStorage`` like main's.

    Raises:
        TypeError: If ``capacity``, ``share``, ``route`` or ``storage`` has the wrong type.
        ValueError: If ``name``, ``capacity`` or ``share`` is out of range, neither ``route`` nor
            ``key`` is given, or the storage's capacity differs.
    """

    name: str
    capacity: int
    share: int | float
    route: Route | None = None
    key: str | int | None = None
    sampler: Sampler | None = None
    storage: Storage | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or self.name == "main":
            raise ValueError(f"name must be a non-empty str other than 'main', got {self.name!r}")
        if isinstance(self.capacity, bool) or not isinstance(self.capacity, int):
            raise TypeError(f"capacity must be an int, got {self.capacity!r}")
        if self.capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {self.capacity}")
        if isinstance(self.share, bool) or not isinstance(self.share, (int, float)):
            raise TypeError(f"share must be an int count or a float fraction, got {self.share!r}")
        if isinstance(self.share, int) and self.share < 0:
            raise ValueError(f"share must be >= 0, got {self.share}")
        if isinstance(self.share, float) and not 0.0 <= self.share <= 1.0:
            raise ValueError(f"share as a fraction must be in [0, 1], got {self.share}")
        if self.route is None and self.key is None:
            raise ValueError(f"partition {self.name!r}: give a route predicate or a key")
        if self.route is not None and not callable(self.route):
            raise TypeError(f"route must be callable, got {self.route!r}")
        if self.storage is not None:
            if not isinstance(self.storage, Storage):
                raise TypeError(f"storage must be a Storage, got {type(self.storage).__name__}")
            if self.storage.capacity != self.capacity:
                raise ValueError(
                    f"storage: capacity {self.storage.capacity} != capacity {self.capacity}"
                )

    def count(self, batch_size: int) -> int:
        """Items this partition asks for in a batch of `batch_size`.

        Args:
            batch_size: The batch size.

        Returns:
            The int share, or floor(share * batch_size) for a fraction.
        """
        if isinstance(self.share, int):
            return self.share
        return math.floor(self.share * batch_size + 1e-9)
