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
    """Predicate: the n-step transition reached a terminal state (the thesis' failures)."""
    return np.asarray(transitions["terminated"], dtype=bool)


def route_flag(name: str) -> Route:
    """Predicate on a per-step flag given to ``add(flags=...)``, OR-ed over the n-step window
    (e.g. ``route_flag("life_lost")`` for the thesis' death partition)."""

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
        """Items this partition asks for in a batch of `batch_size`."""
        if isinstance(self.share, int):
            return self.share
        return math.floor(self.share * batch_size + 1e-9)
