"""`NStepInlet`: raw vector-env steps into a replay, for code that steps its envs by hand."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.nstep import NStepAccumulator
from dqnlib.replay.protocol import TransitionSink
from dqnlib.replay.rows import plain_rows


class NStepInlet:
    """Checks each vector step, turns steps into n-step transitions and hands the completed
    ones to ``replay.extend`` (a ``Collector`` does the same for the envs it steps).

    ``replay`` gives the shapes and dtypes a step must have (``observation_shape``,
    ``observation_dtype``, ``action_shape``, ``action_dtype``); a replay with a
    ``check_keys`` method (a partitioned memory) checks each step's keys before anything is
    accumulated. ``next_obs`` must be the true next observation (the final one when an
    episode ends).

    Args:
        replay: Where completed transitions go.
        num_envs: The number of envs each step holds.
        n_step: Steps summed per transition.
        gamma: The discount factor of the n-step returns.

    Raises:
        ValueError: If ``num_envs`` or ``n_step`` is not an int >= 1, or ``gamma`` is not in [0, 1].
    """

    def __init__(
        self, replay: TransitionSink, *, num_envs: int = 1, n_step: int = 1, gamma: float = 0.99
    ) -> None:
        self.replay = replay
        self.accumulator = NStepAccumulator(num_envs, n_step, gamma)
        self.num_envs = self.accumulator.num_envs
        self.observation_shape = tuple(int(d) for d in replay.observation_shape)
        self.observation_dtype = np.dtype(replay.observation_dtype)
        self.action_shape = tuple(int(d) for d in replay.action_shape)
        self.action_dtype = np.dtype(replay.action_dtype)
        self._obs_batch_shape = (self.num_envs, *self.observation_shape)
        self._action_batch_shape = (self.num_envs, *self.action_shape)
        self._check_keys = getattr(replay, "check_keys", None)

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
    ) -> np.ndarray:
        """Add one vector step; the transitions it completes go to the replay.

        ``env_mask`` (bool per env, optional): envs where it is False contribute no transition
        this step; their episode is cut before it (pending n-step windows are flushed as a
        truncation, bootstrapping from ``obs``).

        Args:
            obs: Observations ``[num_envs, *observation_shape]``.
            action: Actions ``[num_envs, *action_shape]``.
            reward: Finite rewards ``[num_envs]``.
            next_obs: The true next observations, shaped as ``obs``.
            terminated: ``[num_envs]`` bool.
            truncated: ``[num_envs]`` bool.
            key: A per-env key ``[num_envs]`` (partition routing); None: none.
            flags: Per-step bool flags ``[num_envs]`` by name (for ``route_flag``); None: none.
            env_mask: ``[num_envs]`` bool, False for envs that add nothing this step; None: all add.

        Returns:
            What ``replay.extend`` returned for the completed transitions (their slots), or an
                empty int64 array when the step completed none.

        Raises:
            ValueError: If an input has the wrong shape or dtype, a reward is not finite, or a
                key is unknown to the replay.
        """
        if key is None and not flags and env_mask is None:
            step = (obs, action, reward, next_obs, terminated, truncated)
            rows = plain_rows(
                self.accumulator,
                step,
                self._obs_batch_shape,
                self.observation_dtype,
                self._action_batch_shape,
                self.action_dtype,
            )
            if rows is not None:
                return self._extend(rows if rows.rows else None)
        e = self.num_envs
        obs = self._check_obs("obs", obs)
        next_obs = self._check_obs("next_obs", next_obs)
        if env_mask is not None:
            env_mask = self._check_bool("env_mask", env_mask)
            keep = env_mask.reshape((e,) + (1,) * len(self.observation_shape))
            next_obs = np.where(keep, next_obs, obs)
            reward = np.where(env_mask, np.asarray(reward, dtype=np.float64), 0.0)
        action = np.asarray(action)
        if action.shape != self._action_batch_shape:
            raise ValueError(f"action: shape {action.shape}, expected {self._action_batch_shape}")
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
            if self._check_keys is not None:
                self._check_keys(key)
        if flags:
            flags = {name: self._check_bool(f"flags[{name!r}]", f) for name, f in flags.items()}
        transitions = self.accumulator.add(
            obs,
            action,
            reward,
            next_obs,
            terminated,
            truncated,
            key=key,
            flags=flags,
            env_mask=env_mask,
        )
        return self._extend(transitions)

    def _extend(self, transitions: Mapping[str, np.ndarray] | None) -> np.ndarray:
        if transitions is None:
            return np.empty(0, dtype=np.int64)
        slots = self.replay.extend(transitions)
        return np.empty(0, dtype=np.int64) if slots is None else slots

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

    def state_dict(self) -> dict[str, Any]:
        """The pending n-step windows."""
        return {"accumulator": self.accumulator.state_dict()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` returned (for the same ``num_envs`` and ``n_step``).

        Args:
            state: What ``state_dict()`` returned.
        """
        self.accumulator.load_state_dict(state["accumulator"])


LEGACY_ADD = (
    "{name}.add is deprecated since 0.3: a collector feeds the replay through extend(); to add "
    "raw env steps by hand use dqnlib.replay.NStepInlet(replay, num_envs=..., n_step=..., "
    "gamma=...).add(...)"
)


def legacy_inlet(replay: Any, settings: tuple[int, int, float]) -> NStepInlet:
    """The inlet behind a 0.2-style ``replay.add`` (made on first use, with a
    DeprecationWarning): ``settings`` are the ``(num_envs, n_step, gamma)`` the replay was
    built with.

    Args:
        replay: The replay whose deprecated ``add`` was called.
        settings: ``(num_envs, n_step, gamma)``.

    Returns:
        The replay's own inlet (the same one on every call).
    """
    inlet = replay.__dict__.get("_legacy_inlet")
    if inlet is None:
        warnings.warn(
            LEGACY_ADD.format(name=type(replay).__name__), DeprecationWarning, stacklevel=3
        )
        num_envs, n_step, gamma = settings
        inlet = replay._legacy_inlet = NStepInlet(
            replay, num_envs=num_envs, n_step=n_step, gamma=gamma
        )
    return inlet


def deprecated_add(
    replay: Any,
    obs: np.ndarray,
    action: np.ndarray,
    reward: np.ndarray,
    next_obs: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    **kwargs: Any,
) -> None:
    """Deprecated since 0.3: ``NStepInlet(replay, num_envs=..., n_step=...,
    gamma=...).add(...)``. The replay's ``add`` (``ReplayBuffer``, ``PartitionedReplay``): one
    step into the replay's own inlet, made on first use from its deprecated constructor
    arguments (``replay.legacy_settings``).

    Args:
        replay: The replay (``self``).
        obs: Observations ``[num_envs, *observation_shape]``.
        action: Actions ``[num_envs, *action_shape]``.
        reward: Finite rewards ``[num_envs]``.
        next_obs: The true next observations.
        terminated: ``[num_envs]`` bool.
        truncated: ``[num_envs]`` bool.
        **kwargs: ``key``, ``flags``, ``env_mask`` as ``NStepInlet.add`` takes them.
    """
    inlet = legacy_inlet(replay, replay.legacy_settings)
    inlet.add(obs, action, reward, next_obs, terminated, truncated, **kwargs)


def legacy_windows(replay: Any) -> dict[str, Any]:
    """``{"accumulator": ...}``: the deprecated ``add``'s pending windows, once it was used
    (``{}`` before).

    Args:
        replay: The replay being saved.

    Returns:
        The entry to add to the replay's state, or an empty dict.
    """
    inlet = replay.__dict__.get("_legacy_inlet")
    return {} if inlet is None else {"accumulator": inlet.accumulator.state_dict()}


def restore_legacy_windows(
    replay: Any, settings: tuple[int, int, float], state: Mapping[str, Any]
) -> None:
    """Put the deprecated ``add``'s pending windows saved in ``state`` back (none saved, or
    windows never used, as in a trainer's checkpoint of 0.2, where the collector held them:
    nothing to do).

    Args:
        replay: The replay being restored.
        settings: ``(num_envs, n_step, gamma)`` of its deprecated ``add``.
        state: The replay's saved state (its ``accumulator`` entry is read).
    """
    saved = state.get("accumulator")
    if saved is not None and (saved["spec"] is not None or saved["pending"]):
        legacy_inlet(replay, settings).load_state_dict({"accumulator": saved})
