"""n-step returns, computed once per vector step for every env at the same time."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

#: Keys the accumulator emits besides the user's flags (flag names may not reuse them).
TRANSITION_KEYS = (
    "obs",
    "action",
    "reward",
    "discount",
    "next_obs",
    "terminated",
    "env_id",
    "episode_start",
    "key",
)


class NStepAccumulator:
    """Per-env windows of the last `n_step` steps, turned into n-step transitions.

    `add` returns the completed transitions (a dict of arrays, env-major and in time order per
    env) or None. Each has reward = sum_k gamma^k r_k over the m <= n_step steps summed,
    discount = gamma^m * (1 - terminated), next_obs = the observation m steps later, `key` from
    the window's first step and each flag OR-ed over the window. A terminated or truncated env
    flushes all its pending windows (truncated ones keep bootstrapping from the final
    observation). The first add fixes whether `key` is given and which flags exist.

    Args:
        num_envs: The number of envs (an int >= 1).
        n_step: The most steps summed per transition (an int >= 1).
        gamma: The discount factor, in [0, 1].

    Raises:
        ValueError: If a value is out of range.
    """

    def __init__(self, num_envs: int, n_step: int, gamma: float) -> None:
        for name, value in (("num_envs", num_envs), ("n_step", n_step)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        self.num_envs, self.n_step, self.gamma = int(num_envs), int(n_step), float(gamma)
        # powers[j, k] = gamma^(k - j) for k >= j: row j sums a window starting at j.
        offsets = np.arange(self.n_step)[None, :] - np.arange(self.n_step)[:, None]
        self._powers = np.where(offsets >= 0, self.gamma ** np.maximum(offsets, 0), 0.0)
        self._episode_start = np.ones(self.num_envs, dtype=bool)
        self._env_ids = np.arange(self.num_envs)
        self._env_ids.flags.writeable = False
        self._window = np.arange(self.n_step)[None, :]  # [1, n]: step j of a window
        self._first = self._window == 0
        self._discounts = self.gamma ** np.arange(self.n_step + 1)  # gamma^m, m steps summed
        self._head = np.zeros(self.num_envs, dtype=np.int64)
        self._count = np.zeros(self.num_envs, dtype=np.int64)
        self._pending: dict[str, np.ndarray] = {}
        self._flags: dict[str, np.ndarray] = {}
        self._spec: tuple[bool, tuple[str, ...]] | None = None
        self._gamma_powers = self._powers[0].tolist()  # gamma^k as floats, for `add_plain`
        #: True once a single-env accumulator has fixed "no key, no flags": a caller may then
        #: push its steps with `add_plain`, which skips the checks and the array work of `add`.
        self.plain_single = False

    def add_plain(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> list[Row]:
        """Push one step of the single env (only when `plain_single`; rows, not batches).

        Returns the completed transitions, oldest first, as (obs, action, reward, discount,
        next_obs, terminated, episode_start): what `add` would return for the same step. obs
        and action may be views of the pending windows, valid until the next push.

        Args:
            obs: The observation (leading dim 1).
            action: The action (leading dim 1).
            reward: The reward.
            next_obs: The true next observation (the final one at an episode's end).
            terminated: Whether the episode terminated.
            truncated: Whether it was truncated.
        """
        done = terminated or truncated
        n, gamma = self.n_step, self.gamma
        if n == 1:
            start = bool(self._episode_start[0])
            self._episode_start[0] = done
            return [
                (obs, action, reward, 0.0 if terminated else gamma, next_obs, terminated, start)
            ]
        pending = self._pending  # allocated by the general `add` that fixed the spec
        head, count = int(self._head[0]), int(self._count[0])
        write = (head + count) % n
        pending["obs"][0, write] = obs
        pending["action"][0, write] = action
        pending["reward"][0, write] = reward
        pending["start"][0, write] = self._episode_start[0]
        count += 1
        self._episode_start[0] = done
        starts = range(count) if done else (0,) if count == n else ()
        out = []
        if starts:
            ring, starts_ring = pending["reward"][0].tolist(), pending["start"][0].tolist()
            rewards = [ring[(head + k) % n] for k in range(count)]
            powers = self._gamma_powers
            alive = 0.0 if terminated else 1.0
            for start in starts:
                summed = sum(powers[k] * rewards[start + k] for k in range(count - start))
                src = (head + start) % n
                discount = gamma ** (count - start) * alive
                first = starts_ring[src]
                row = (pending["obs"][0, src], pending["action"][0, src], summed, discount)
                out.append((*row, next_obs, terminated, first))
        if done:
            head, count = 0, 0
        elif count == n:
            head, count = (head + 1) % n, n - 1
        self._head[0], self._count[0] = head, count
        return out

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        key: np.ndarray | None = None,
        flags: Mapping[str, np.ndarray] | None = None,
        env_mask: np.ndarray | None = None,
    ) -> dict[str, np.ndarray] | None:
        """Push one vector step (leading dim num_envs); return the completed transitions.

        Envs where ``env_mask`` is False add no step: their episode ends before it, pending
        windows are flushed bootstrapping from ``next_obs`` (pass their current obs there).

        Args:
            obs: Observations ``[num_envs, ...]``.
            action: Actions ``[num_envs, ...]``.
            reward: Rewards ``[num_envs]``.
            next_obs: The true next observations (the final ones where an episode ends).
            terminated: ``[num_envs]`` bool.
            truncated: ``[num_envs]`` bool.
            key: A per-env key ``[num_envs]`` (routes to a partition); None: none. Given on every
                add or on none.
            flags: Per-step bool flags ``[num_envs]`` by name (OR-ed over the window); the same
                names on every add.
            env_mask: ``[num_envs]`` bool, False for envs that add no step; None: all add.

        Returns:
            The completed transitions (obs, action, reward, discount, next_obs, terminated, env_id,
                episode_start, key if given, the flags), or None.

        Raises:
            ValueError: If ``key`` or the flag names change between adds, or a flag reuses a
                transition key.
        """
        flags = dict(flags) if flags else {}
        if flags or self._spec != (key is not None, ()):  # the common case needs no check
            self._check_spec(key, flags)
        terminated = np.asarray(terminated, dtype=bool)
        done = terminated | np.asarray(truncated, dtype=bool)
        if env_mask is not None:
            env_mask = np.asarray(env_mask, dtype=bool)
            terminated = terminated & env_mask
            done = done | ~env_mask
        if self.n_step == 1 and env_mask is not None and not env_mask.all():
            out = self._single_step(obs, action, reward, next_obs, terminated, done, key, flags)
            return {name: value[env_mask] for name, value in out.items()}
        if self.n_step == 1:
            return self._single_step(obs, action, reward, next_obs, terminated, done, key, flags)
        return self._add_window(
            obs, action, reward, next_obs, terminated, done, key, flags, env_mask
        )

    def _single_step(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        done: np.ndarray,
        key: np.ndarray | None,
        flags: dict[str, np.ndarray],
    ) -> dict[str, np.ndarray]:
        """n_step = 1: every step is a transition; no windows are kept."""
        out = {
            "obs": obs,
            "action": action,
            "reward": np.asarray(reward, dtype=np.float64),
            "discount": np.where(terminated, 0.0, self.gamma),
            "next_obs": next_obs,
            "terminated": terminated,
            "env_id": self._env_ids,
            "episode_start": self._episode_start,
        }
        if key is not None:
            out["key"] = np.asarray(key)
        out.update({name: np.asarray(f, dtype=bool) for name, f in flags.items()})
        self._episode_start = done
        return out

    def _add_window(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        done: np.ndarray,
        key: np.ndarray | None,
        flags: dict[str, np.ndarray],
        env_mask: np.ndarray | None = None,
    ) -> dict[str, np.ndarray] | None:
        n, rows, head = self.n_step, self._env_ids, self._head
        step = {"obs": obs, "action": action, "reward": reward, "start": self._episode_start}
        if key is not None:
            step["key"] = np.asarray(key)
        if key is not None or len(self._pending) != len(step) or len(self._flags) != len(flags):
            self._allocate(step, flags)  # else every window array exists, none to widen
        write = (head + self._count) % n
        if env_mask is None:  # every env adds its step: no subset to pick
            for name, value in step.items():
                self._pending[name][rows, write] = value
            for name, value in flags.items():
                self._flags[name][rows, write] = value
            self._count += 1
        else:
            kept = rows[env_mask]  # masked envs add no step
            for name, value in step.items():
                self._pending[name][kept, write[kept]] = np.asarray(value)[kept]
            for name, value in flags.items():
                self._flags[name][kept, write[kept]] = np.asarray(value)[kept]
            self._count += env_mask
        self._episode_start = done
        count = self._count
        full = count == n
        slots = (head[:, None] + self._window) % n  # [env, j] -> ring slot of window step j
        rewards = self._pending["reward"][rows[:, None], slots]
        ended = np.count_nonzero(done) > 0
        if ended:
            filled = self._window < count[:, None]
            emit = filled & (done[:, None] | (self._first & full[:, None]))
            env, start = np.nonzero(emit)
            rewards = np.where(filled, rewards, 0.0)
            src, terminal = slots[env, start], terminated[env]
            discount = self._discounts[count[env] - start] * (1.0 - terminal)
        else:  # no episode ends: each full window hands out its first step, nothing more
            env = full.nonzero()[0]
            start, src, filled, terminal = 0, head[env], full[:, None], terminated[env]
            discount = self._discounts[count[env]]  # all n steps, none terminal
        if len(env) == 0:
            return None
        # The emitted rows are filled wherever they are read, so the rows left unzeroed when
        # no episode ends change no emitted return (each row of the product is its own).
        returns = rewards @ self._powers.T  # returns[e, j] = sum_k gamma^k r[e, j + k]
        out = {
            "obs": self._pending["obs"][env, src],
            "action": self._pending["action"][env, src],
            "reward": returns[env, start],
            "discount": discount,
            "next_obs": next_obs[env],
            "terminated": terminal,
            "env_id": env,
            "episode_start": self._pending["start"][env, src],
        }
        if key is not None:
            out["key"] = self._pending["key"][env, src]
        for name, pending in self._flags.items():
            inside = pending[rows[:, None], slots] & filled
            suffix_or = np.logical_or.accumulate(inside[:, ::-1], axis=1)[:, ::-1]
            out[name] = suffix_or[env, start]
        if ended:
            self._head = np.where(full & ~done, (head + 1) % n, np.where(done, 0, head))
            self._count = np.where(done, 0, np.where(full, n - 1, count))
        else:
            self._head = (head + full) % n
            self._count = count - full
        return out

    def _check_spec(self, key: np.ndarray | None, flags: dict[str, np.ndarray]) -> None:
        spec = (key is not None, tuple(sorted(flags)))
        clash = set(flags) & set(TRANSITION_KEYS)
        if clash:
            raise ValueError(f"flags: names {sorted(clash)} are reserved transition keys")
        if self._spec is None:
            self._spec = spec
            self._update_plain()
        elif spec[0] != self._spec[0]:
            raise ValueError("key: give a key on every add or on none")
        elif spec[1] != self._spec[1]:
            raise ValueError(f"flags: expected names {list(self._spec[1])}, got {list(spec[1])}")

    def _allocate(self, step: dict[str, np.ndarray], flags: dict[str, np.ndarray]) -> None:
        shape = (self.num_envs, self.n_step)
        for name, value in step.items():
            value = np.asarray(value)
            dtype = np.float64 if name == "reward" else value.dtype
            pending = self._pending.get(name)
            if pending is None:
                self._pending[name] = np.zeros(shape + value.shape[1:], dtype=dtype)
            elif name == "key" and value.dtype.itemsize > pending.dtype.itemsize:
                self._pending[name] = pending.astype(value.dtype)  # wider strings
        for name in flags:
            self._flags.setdefault(name, np.zeros(shape, dtype=bool))

    def state_dict(self) -> dict[str, Any]:
        """Pending windows, episode-start marks and the key/flag spec (copies)."""
        return {
            "episode_start": self._episode_start.copy(),
            "head": self._head.copy(),
            "count": self._count.copy(),
            "pending": {name: a.copy() for name, a in self._pending.items()},
            "flags": {name: a.copy() for name, a in self._flags.items()},
            "spec": None if self._spec is None else [self._spec[0], list(self._spec[1])],
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what `state_dict` returned (for the same num_envs and n_step).

        Args:
            state: What ``state_dict()`` returned.

        Raises:
            ValueError: If it was saved for another number of envs.
        """
        episode_start = np.asarray(state["episode_start"], dtype=bool)
        if episode_start.shape != (self.num_envs,):
            raise ValueError(f"state: saved for {episode_start.shape} envs, not {self.num_envs}")
        self._episode_start = episode_start.copy()
        self._head = np.asarray(state["head"], dtype=np.int64).copy()
        self._count = np.asarray(state["count"], dtype=np.int64).copy()
        self._pending = {name: np.array(a) for name, a in state["pending"].items()}
        self._flags = {name: np.array(a, dtype=bool) for name, a in state["flags"].items()}
        spec = state["spec"]
        self._spec = None if spec is None else (bool(spec[0]), tuple(spec[1]))
        self._update_plain()

    def _update_plain(self) -> None:
        self.plain_single = self.num_envs == 1 and self._spec == (False, ())


Row = tuple[np.ndarray, np.ndarray, float, float, np.ndarray, bool, bool]
"""One completed transition: (obs, action, reward, discount, next_obs, terminated,
episode_start)."""
