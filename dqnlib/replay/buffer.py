"""`ReplayBuffer`: a storage and a sampler, filled through `extend`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.batch import Batch, check_batch_size
from dqnlib.replay.inlet import deprecated_add, legacy_windows, restore_legacy_windows
from dqnlib.replay.rows import Rows
from dqnlib.replay.samplers import Sampler, UniformSampler
from dqnlib.replay.storage import ArrayStorage, SingleAddStorage, Storage


class ReplayBuffer:
    """Experience replay: a storage and a pluggable sampler.

    One way in: ``extend(transitions)`` stores completed n-step transitions, as a
    ``Collector`` or an ``NStepInlet`` (for envs stepped by hand) hands them out. Sampling is
    with replacement. ``seed`` seeds the default uniform sampler (ignored when ``sampler`` is
    given).

    Args:
        capacity: Transitions held (an int > 0).
        observation_shape: The shape of one observation.
        observation_dtype: The observations' dtype (kept in storage).
        sampler: Which slots a batch uses; None: ``UniformSampler(seed)``.
        storage: An empty storage of ``capacity`` transitions; None: an ``ArrayStorage``.
        action_dtype: The actions' dtype; default int64.
        action_shape: The shape of one action; default ``()`` (a Discrete action).
        seed: Seeds the default sampler (ignored with ``sampler``).
        num_envs: Deprecated since 0.3 (the settings of the deprecated ``add``; use an
            ``NStepInlet``).
        n_step: Deprecated since 0.3, as ``num_envs``.
        gamma: Deprecated since 0.3, as ``num_envs``.

    Raises:
        TypeError: If ``capacity`` is not an int.
        ValueError: If ``capacity`` <= 0 or differs from the storage's.
    """

    def __init__(
        self,
        capacity: int,
        observation_shape: Sequence[int],
        observation_dtype: np.typing.DTypeLike,
        *,
        sampler: Sampler | None = None,
        storage: Storage | None = None,
        action_dtype: np.typing.DTypeLike = np.int64,
        action_shape: Sequence[int] = (),
        seed: int | np.random.Generator | None = None,
        num_envs: int | None = None,
        n_step: int | None = None,
        gamma: float | None = None,
    ) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)):
            raise TypeError(f"capacity must be an int, got {capacity!r}")
        if capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {capacity}")
        self.capacity = int(capacity)
        self.observation_shape = tuple(int(d) for d in observation_shape)
        self.observation_dtype = np.dtype(observation_dtype)
        self.action_shape = tuple(int(d) for d in action_shape)
        self.action_dtype = np.dtype(action_dtype)
        if storage is None:
            storage = ArrayStorage(
                self.capacity,
                self.observation_shape,
                self.observation_dtype,
                action_shape=self.action_shape,
                action_dtype=self.action_dtype,
            )
        elif storage.capacity != self.capacity:
            raise ValueError(f"storage: capacity {storage.capacity} != capacity {capacity}")
        self.storage = storage
        self.sampler: Sampler = UniformSampler(seed) if sampler is None else sampler
        self.legacy_settings = (num_envs or 1, n_step or 1, 0.99 if gamma is None else gamma)

    def __len__(self) -> int:
        return len(self.storage)

    @property
    def storage(self) -> Storage:
        """Where the transitions live (replaceable by an empty storage of the same capacity)."""
        return self._storage

    @storage.setter
    def storage(self, storage: Storage) -> None:
        self._storage = storage
        # The private fast path: one env's rows written one at a time, no arrays stacked.
        self._writes_rows = isinstance(storage, SingleAddStorage)

    @property
    def uses_priorities(self) -> bool:
        """Whether ``update_priorities`` changes anything (the sampler's declaration), so a
        learner may skip computing priorities."""
        return self.sampler.uses_priorities

    def fill_levels(self) -> dict[str, int]:
        """Transitions held, by part (a plain buffer has only ``main``)."""
        return {"main": len(self.storage)}

    def extend(
        self, transitions: Mapping[str, np.ndarray], parts: np.ndarray | None = None
    ) -> np.ndarray:
        """Store completed transitions (the dict an n-step accumulator emits); the sampler
        hears of their slots.

        Args:
            transitions: Arrays by name with one common leading length.
            parts: Each transition's part, as a partitioned memory takes them: all 0 here (one
                part); None: part 0.

        Returns:
            int64 slots, in input order, for ``update_priorities``.

        Raises:
            ValueError: If a part is not 0.
        """
        if parts is not None and np.any(np.asarray(parts) != 0):
            raise ValueError("parts: a replay of one part takes only part 0")
        if self._writes_rows and type(transitions) is Rows:
            write = self.storage.add_one
            slots = np.array(
                [write(o, a, r, d, n) for o, a, r, d, n, _, _ in transitions.rows], dtype=np.int64
            )
            if len(slots) and not self.sampler.uniform:
                self.sampler.on_add(slots)
            return slots
        slots = self.storage.add(transitions)
        self.sampler.on_add(slots)
        return slots

    add = deprecated_add  # 0.2's raw-step door, onto an NStepInlet

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """Draw a batch (with replacement); `step` drives annealed samplers (PER beta).

        Args:
            batch_size: Rows to draw (an int > 0).
            step: The env step, for annealed samplers.

        Returns:
            The batch (``partition`` None).

        Raises:
            TypeError: If ``batch_size`` is not an int.
            ValueError: If ``batch_size`` <= 0 or the buffer is empty.
        """
        size = len(self.storage)
        if not (type(batch_size) is int and batch_size > 0):
            check_batch_size(batch_size)
        if size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        indices, weights = self.sampler.sample(size, batch_size, step)
        data = self.storage.get(indices)
        return Batch(
            data["obs"],
            data["action"],
            data["reward"],
            data["discount"],
            data["next_obs"],
            weights,
            indices,
        )

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Give sampled slots priority |td_error| (no-op for uniform sampling).

        Args:
            indices: The batch's ``indices``.
            td_errors: Per-row errors, same shape (absolute values taken).

        Raises:
            ValueError: If the shapes differ, or the sampler rejects the values.
        """
        indices, td_errors = np.asarray(indices, dtype=np.int64), np.asarray(td_errors)
        if indices.shape != td_errors.shape:
            raise ValueError(f"td_errors: shape {td_errors.shape} != indices {indices.shape}")
        self.sampler.update_priorities(indices, np.abs(td_errors, dtype=np.float64))

    def state_dict(self) -> dict[str, Any]:
        """Storage and sampler (and the deprecated ``add``'s pending windows, once used)."""
        state = {"storage": self.storage.state_dict(), "sampler": self.sampler.state_dict()}
        return state | legacy_windows(self)

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what `state_dict` returned into a buffer built with the same arguments.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.storage.load_state_dict(state["storage"])
        self.sampler.load_state_dict(state["sampler"])
        restore_legacy_windows(self, self.legacy_settings, state)
