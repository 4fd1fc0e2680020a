"""`ReplayBuffer`: input checks + n-step accumulator + storage + sampler, and its `Batch`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dqnlib.replay.nstep import NStepAccumulator
from dqnlib.replay.samplers import Sampler, UniformSampler
from dqnlib.replay.storage import ArrayStorage, SingleAddStorage, Storage

_ONE = (1,)
_BOOL = np.dtype(bool)


@dataclass(slots=True)
class Batch:
    """A sampled batch; every field has leading dim batch_size.

    discount = gamma^m * (1 - terminated) for the m steps summed in reward; weights are the
    importance weights (float32, ones for uniform sampling); indices go back to
    `update_priorities`.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    discount: np.ndarray
    next_obs: np.ndarray
    weights: np.ndarray
    indices: np.ndarray


def check_batch_size(batch_size: int) -> None:
    """batch_size must be an int > 0."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)):
        raise TypeError(f"batch_size must be an int, got {batch_size!r}")
    if batch_size <= 0:
        raise ValueError(f"batch_size must be > 0, got {batch_size}")


class ReplayBuffer:
    """Experience replay for vector envs: n-step returns on add, a pluggable sampler.

    `add` takes arrays with leading dim num_envs; `next_obs` must be the true next observation
    (the final one when an episode ends). Sampling is with replacement. `seed` seeds the
    default uniform sampler (ignored when `sampler` is given).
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
        # What the single-add path found for the storage and sampler it last saw (both may be
        # replaced after construction, e.g. by PartitionedReplay): recomputed when they change.
        self._one_storage: Storage | None = None
        self._one_sampler: Sampler | None = None
        self._write_one: Any = None  # the storage's add_one, or None
        self._tell_sampler = True  # False for a plain UniformSampler (it ignores on_add)

    def __len__(self) -> int:
        return len(self.storage)

    @property
    def uses_priorities(self) -> bool:
        """Whether ``update_priorities`` changes anything: False for a plain uniform sampler,
        so a learner may skip computing priorities for it."""
        return type(self.sampler) is not UniformSampler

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
        """
        if (
            self.accumulator.plain_single
            and key is None
            and not flags
            and env_mask is None
            and self._add_one(obs, action, reward, next_obs, terminated, truncated)
        ):
            return
        transitions = self.accumulate(
            obs, action, reward, next_obs, terminated, truncated,
            key=key, flags=flags, env_mask=env_mask,
        )  # fmt: skip
        if transitions is not None:
            self.store(transitions)

    def _add_one(
        self,
        obs: Any,
        action: Any,
        reward: Any,
        next_obs: Any,
        terminated: Any,
        truncated: Any,
    ) -> bool:
        """Push one plain step of one env through `NStepAccumulator.add_plain` and write what it
        completes straight into a `SingleAddStorage`.

        Returns False, having done nothing, unless every input is a numpy array of exactly the
        expected shape and dtype (obs and next_obs of observation_dtype, action of
        action_dtype, bool terminated and truncated) with a finite float reward; the general
        path then converts, or raises its errors.
        """
        storage, sampler = self.storage, self.sampler
        if storage is not self._one_storage or sampler is not self._one_sampler:
            self._bind_one(storage, sampler)
        write = self._write_one
        try:
            shape, dtype = self._obs_batch_shape, self.observation_dtype
            if not (
                write is not None
                and obs.shape == shape
                and next_obs.shape == shape
                and obs.dtype is dtype
                and next_obs.dtype is dtype
                and action.shape == self._one_shape
                and action.dtype is self.action_dtype
                and reward.shape == _ONE
                and terminated.shape == _ONE
                and truncated.shape == _ONE
                and terminated.dtype is _BOOL
                and truncated.dtype is _BOOL
            ):
                return False
        except AttributeError:  # not arrays: the general path converts them
            return False
        r = reward.item()
        if type(r) is not float or not math.isfinite(r):
            return False
        transitions = self.accumulator.add_plain(
            obs[0], action[0], r, next_obs[0], terminated.item(), truncated.item()
        )
        slots = [write(*transition) for transition in transitions]
        if slots and self._tell_sampler:
            sampler.on_add(np.array(slots, dtype=np.int64))
        return True

    def _bind_one(self, storage: Storage, sampler: Sampler) -> None:
        self._one_storage, self._one_sampler = storage, sampler
        self._write_one = storage.add_one if isinstance(storage, SingleAddStorage) else None
        self._tell_sampler = type(sampler) is not UniformSampler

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
        """Check one vector step and run the n-step accumulator (nothing is stored)."""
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
        """Write accumulated transitions to storage, tell the sampler; return the slots."""
        slots = self.storage.add(transitions)
        self.sampler.on_add(slots)
        return slots

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """Draw a batch (with replacement); `step` drives annealed samplers (PER beta)."""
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
        """Give sampled slots priority |td_error| (no-op for uniform sampling)."""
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
        """Restore what `state_dict` returned into a buffer built with the same arguments."""
        self.storage.load_state_dict(state["storage"])
        self.sampler.load_state_dict(state["sampler"])
        self.accumulator.load_state_dict(state["accumulator"])
