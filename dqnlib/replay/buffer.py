"""`ReplayBuffer`: storage + sampler, with input checks and an n-step accumulator for `add`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.batch import Batch, check_batch_size
from dqnlib.replay.nstep import NStepAccumulator, Row, plain_rows
from dqnlib.replay.samplers import Sampler, UniformSampler
from dqnlib.replay.storage import ArrayStorage, SingleAddStorage, Storage


class ReplayBuffer:
    """Experience replay for vector envs: a storage and a pluggable sampler.

    Two ways in: `extend(transitions)` (and `add_rows`) store transitions already turned into
    n-step ones, as a `Collector` hands them out; `add(...)` takes raw vector steps and runs
    the buffer's own n-step accumulator (`n_step`, `gamma`) first, for standalone use. `add`
    takes arrays with leading dim num_envs; `next_obs` must be the true next observation (the
    final one when an episode ends). Sampling is with replacement. `seed` seeds the default
    uniform sampler (ignored when `sampler` is given).

    Args:
        capacity: Transitions held (an int > 0).
        observation_shape: The shape of one observation.
        observation_dtype: The observations' dtype (kept in storage).
        num_envs: The number of envs ``add`` takes steps of.
        n_step: Steps summed per transition by ``add``'s accumulator.
        gamma: The discount factor of ``add``'s accumulator.
        sampler: Which slots a batch uses; None: ``UniformSampler(seed)``.
        storage: An empty storage of ``capacity`` transitions; None: an ``ArrayStorage``.
        action_dtype: The actions' dtype; default int64.
        action_shape: The shape of one action; default ``()`` (a Discrete action).
        seed: Seeds the default sampler (ignored with ``sampler``).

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
        num_envs: int = 1,
        n_step: int = 1,
        gamma: float = 0.99,
        sampler: Sampler | None = None,
        storage: Storage | None = None,
        action_dtype: np.typing.DTypeLike = np.int64,
        action_shape: Sequence[int] = (),
        seed: int | np.random.Generator | None = None,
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
        self.num_envs = num_envs
        self._obs_batch_shape = (num_envs, *self.observation_shape)
        self.accumulator = NStepAccumulator(num_envs, n_step, gamma)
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
        self._one_shape = (1, *self.action_shape)
        self.accepts_rows = isinstance(storage, SingleAddStorage)

    def __len__(self) -> int:
        return len(self.storage)

    @property
    def uses_priorities(self) -> bool:
        """Whether ``update_priorities`` changes anything (the sampler's declaration), so a
        learner may skip computing priorities."""
        return self.sampler.uses_priorities

    def fill_levels(self) -> dict[str, int]:
        """Transitions held, by part (a plain buffer has only ``main``)."""
        return {"main": len(self.storage)}

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        *,
        key: np.ndarray | Sequence[Any] | None = None,
        flags: Mapping[str, np.ndarray] | None = None,
        env_mask: np.ndarray | None = None,
    ) -> None:
        """Add one vector step; completed n-step transitions go to storage.

        ``env_mask`` (bool per env, optional): envs where it is False contribute no transition
        this step; their episode is cut before it (pending n-step windows are flushed as a
        truncation, bootstrapping from ``obs``). The loop uses it to drop non-finite steps.

        Args:
            obs: Observations ``[num_envs, *observation_shape]``.
            action: Actions ``[num_envs, *action_shape]``.
            reward: Finite rewards ``[num_envs]``.
            next_obs: The true next observations, shaped as ``obs``.
            terminated: ``[num_envs]`` bool.
            truncated: ``[num_envs]`` bool.
            key: A per-env key ``[num_envs]`` (partition routing); None: none.
            flags: Per-step bool flags ``[num_envs]`` by name; None: none.
            env_mask: ``[num_envs]`` bool, False for envs that add nothing this step; None: all add.

        Raises:
            ValueError: If an input has the wrong shape or dtype, or a reward is not finite.
        """
        if self.accepts_rows and key is None and not flags and env_mask is None:
            step = (obs, action, reward, next_obs, terminated, truncated)
            rows = plain_rows(
                self.accumulator, step, self._obs_batch_shape, self.observation_dtype,
                self._one_shape, self.action_dtype,
            )  # fmt: skip
            if rows is not None:
                self.add_rows(rows)
                return
        transitions = self.accumulate(
            obs, action, reward, next_obs, terminated, truncated,
            key=key, flags=flags, env_mask=env_mask,
        )  # fmt: skip
        if transitions is not None:
            self.store(transitions)

    def add_rows(self, rows: Sequence[Row]) -> None:
        """Store completed transitions given as rows ``(obs, action, reward, discount,
        next_obs)`` (only when ``accepts_rows``: the storage writes single rows); the sampler
        hears of them in one call, as it would of one ``extend``.

        Args:
            rows: The completed transitions, oldest first.
        """
        write = self.storage.add_one
        slots = [write(*row) for row in rows]
        if slots and not self.sampler.uniform:
            self.sampler.on_add(np.array(slots, dtype=np.int64))

    def extend(self, transitions: Mapping[str, np.ndarray]) -> None:
        """Store completed transitions (the dict an n-step accumulator emits).

        Args:
            transitions: Arrays by name with one common leading length.
        """
        self.store(transitions)

    def extend_indexed(
        self, transitions: Mapping[str, np.ndarray], parts: np.ndarray | None = None
    ) -> np.ndarray:
        """Store transitions; returns their slots for ``update_priorities`` (``parts``, as a
        partitioned memory takes them, must be all 0 here: one part).

        Args:
            transitions: Arrays by name with one common leading length.
            parts: Each transition's part (all 0 here); None: part 0.

        Returns:
            int64 slots, in input order.

        Raises:
            ValueError: If a part is not 0.
        """
        if parts is not None and np.any(np.asarray(parts) != 0):
            raise ValueError("parts: a replay of one part takes only part 0")
        return self.store(transitions)

    def accumulate(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        *,
        key: np.ndarray | Sequence[Any] | None = None,
        flags: Mapping[str, np.ndarray] | None = None,
        env_mask: np.ndarray | None = None,
    ) -> dict[str, np.ndarray] | None:
        """Check one vector step and run the n-step accumulator (nothing is stored).

        Args:
            obs: Observations ``[num_envs, *observation_shape]``.
            action: Actions ``[num_envs, *action_shape]``.
            reward: Finite rewards ``[num_envs]``.
            next_obs: The true next observations, shaped as ``obs``.
            terminated: ``[num_envs]`` bool.
            truncated: ``[num_envs]`` bool.
            key: A per-env key ``[num_envs]``; None: none.
            flags: Per-step bool flags ``[num_envs]`` by name; None: none.
            env_mask: ``[num_envs]`` bool, False for envs that add nothing this step; None: all add.

        Returns:
            The completed transitions, or None.

        Raises:
            ValueError: If an input has the wrong shape or dtype, or a reward is not finite.
        """
        e = self.num_envs
        obs = self._check_obs("obs", obs)
        next_obs = self._check_obs("next_obs", next_obs)
        if env_mask is not None:
            env_mask = self._check_bool("env_mask", env_mask)
            keep = env_mask.reshape((e,) + (1,) * len(self.observation_shape))
            next_obs = np.where(keep, next_obs, obs)
            reward = np.where(env_mask, np.asarray(reward, dtype=np.float64), 0.0)
        action = np.asarray(action)
        if action.shape != (e, *self.action_shape):
            raise ValueError(f"action: shape {action.shape}, expected {(e, *self.action_shape)}")
        if action.dtype != self.action_dtype and not np.can_cast(
            action.dtype, self.action_dtype, casting="same_kind"
        ):
            raise ValueError(f"action: dtype {action.dtype} does not fit {self.action_dtype}")
        reward = np.asarray(reward, dtype=np.float64)
        if reward.shape != (e,):
            raise ValueError(f"reward: shape {reward.shape}, expected ({e},)")
        # One reduction: a finite sum means finite rewards (a non-finite one may be overflow).
        if not math.isfinite(reward[0] if e == 1 else np.add.reduce(reward)) and not np.all(
            np.isfinite(reward)
        ):
            raise ValueError(f"reward: must be finite, got {reward}")
        terminated = self._check_bool("terminated", terminated)
        truncated = self._check_bool("truncated", truncated)
        if key is not None:
            key = np.asarray(key)
            if key.shape != (e,):
                raise ValueError(f"key: shape {key.shape}, expected ({e},)")
        if flags:
            flags = {name: self._check_bool(f"flags[{name!r}]", f) for name, f in flags.items()}
        return self.accumulator.add(
            obs, action, reward, next_obs, terminated, truncated,
            key=key, flags=flags, env_mask=env_mask,
        )  # fmt: skip

    def _check_obs(self, name: str, value: np.ndarray) -> np.ndarray:
        value = np.asarray(value)
        if value.shape != self._obs_batch_shape:
            raise ValueError(f"{name}: shape {value.shape}, expected {self._obs_batch_shape}")
        if value.dtype == self.observation_dtype:
            return value
        if not np.can_cast(value.dtype, self.observation_dtype, casting="same_kind"):
            raise ValueError(f"{name}: dtype {value.dtype} does not fit {self.observation_dtype}")
        return value.astype(self.observation_dtype)

    def _check_bool(self, name: str, value: np.ndarray) -> np.ndarray:
        value = np.asarray(value)
        if value.shape != (self.num_envs,):
            raise ValueError(f"{name}: shape {value.shape}, expected ({self.num_envs},)")
        return value if value.dtype == bool else value.astype(bool)

    def store(self, transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        """Write accumulated transitions to storage, tell the sampler; return the slots.

        Args:
            transitions: Completed transitions, arrays by name.

        Returns:
            int64 slots.
        """
        slots = self.storage.add(transitions)
        self.sampler.on_add(slots)
        return slots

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
        """Storage, sampler and pending n-step windows."""
        return {
            "storage": self.storage.state_dict(),
            "sampler": self.sampler.state_dict(),
            "accumulator": self.accumulator.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what `state_dict` returned into a buffer built with the same arguments.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.storage.load_state_dict(state["storage"])
        self.sampler.load_state_dict(state["sampler"])
        self.accumulator.load_state_dict(state["accumulator"])
