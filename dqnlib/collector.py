"""Collection apart from learning: a `Collector` steps a vector env with an actor and hands
completed n-step transitions to a sink (a replay, or anything that takes them)."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from dqnlib.episodes import Actor, EpisodeRecord, NonFiniteError, StepCheck, StepOutcome
from dqnlib.replay.nstep import NStepAccumulator
from dqnlib.replay.protocol import TransitionSink
from dqnlib.replay.rows import plain_rows
from dqnlib.spaces import action_offset, observation_layout

__all__ = ["Actor", "Collector", "EpisodeRecord", "NonFiniteError", "StepOutcome", "info_column"]


def info_column(info: dict[str, Any], name: str, num_envs: int, fill: Any) -> np.ndarray:
    """One per-env field of a vector env's info dict, ``fill`` where the env did not report it.

    Args:
        info: A vector env's info dict (with ``_name`` masks).
        name: The field.
        num_envs: The number of envs.
        fill: The value where the env did not report it.

    Returns:
        ``[num_envs]`` array.
    """
    if name not in info:
        return np.full(num_envs, fill)
    values = np.asarray(info[name])
    mask = info.get(f"_{name}")
    if mask is None:
        return values
    return np.where(mask, values, fill)


class Collector:
    """Steps ``env`` (a vector env that never resets itself) with ``actor`` into ``sink``.

    Owns the episode bookkeeping (returns, lengths, scores, indices for random episodes), the
    partition key read from each reset's info (``key_info``), per-step flags read from the
    step info (``flag_infos``), the non-finite checks (``nonfinite``: raise naming the env
    step and field, or drop the transition and cut the episode) and the n-step accumulator:
    the sink receives completed n-step transitions through ``extend`` (one env's plain steps
    as ``Rows``). Observations are encoded as ``dqnlib.spaces`` lays them out (float boxes
    as float32, Dict/Tuple spaces as structured arrays) before the actor or the sink sees
    them; actions are shifted by the action space's ``start``. Picklable when the env, actor
    and sink are, so it can run in another process. An actor with ``recurrent`` True (a
    recurrent network) has its states reset where envs reset (``reset_state(mask)``), and
    with ``n_step`` 1 each transition carries the state it acted from (``state``, from
    ``recurrent_state``), which a sequence replay stores.

    Args:
        env: A gymnasium vector env with autoreset disabled (``dqnlib.envs.make_vec_env`` builds
            one).
        actor: What picks the actions (e.g. a ``DQNAgent``).
        sink: Where completed transitions go (a replay).
        n_step: Steps summed per transition.
        gamma: The discount factor of the n-step returns.
        key_info: The reset info field whose value is each episode's partition key; None: no keys.
        flag_infos: Step info fields handed on as per-step bool flags (for ``route_flag``).
        score_info: The step info field summed into each episode's ``score`` (the game's own
            reward, which the MinAtar and thesis-reward wrappers keep there); None: no score.
        nonfinite: "raise" (a ``NonFiniteError``) or "drop" (skip the transition and cut the
            episode) on a NaN or infinite reward or observation.
        seed: The seed of the envs' first reset; None: unseeded.

    Raises:
        TypeError: If ``env`` is not a ``VectorEnv``.
        ValueError: If ``env`` resets itself or ``nonfinite`` is unknown.
    """

    learns = False

    def __init__(
        self,
        env: gym.vector.VectorEnv,
        actor: Actor,
        sink: TransitionSink,
        *,
        n_step: int = 1,
        gamma: float = 0.99,
        key_info: str | None = None,
        flag_infos: Sequence[str] = (),
        score_info: str | None = "raw_reward",
        nonfinite: Literal["raise", "drop"] = "raise",
        seed: int | None = 0,
    ) -> None:
        if not isinstance(env, gym.vector.VectorEnv):
            raise TypeError(f"env must be a gymnasium.vector.VectorEnv, got {type(env).__name__}")
        mode = env.metadata.get("autoreset_mode")
        if mode != gym.vector.AutoresetMode.DISABLED:
            raise ValueError(
                f"env autoreset_mode must be AutoresetMode.DISABLED (the collector resets "
                f"finished envs itself), got {mode}; build it with dqnlib.envs.make_vec_env"
            )
        if nonfinite not in ("raise", "drop"):
            raise ValueError(f"nonfinite must be 'raise' or 'drop', got {nonfinite!r}")
        self.env, self.actor, self.sink = env, actor, sink
        self._recurrent = getattr(actor, "recurrent", False) is True
        self.num_envs = n = env.num_envs
        self.accumulator = NStepAccumulator(n, n_step, gamma)
        self.key_info, self.flag_infos = key_info, tuple(flag_infos)
        self._unreported = set(self.flag_infos)  # flag fields no step info has held yet
        self.score_info, self.nonfinite, self.seed = score_info, nonfinite, seed
        self.layout = observation_layout(env.single_observation_space)
        self.checks = StepCheck(self.layout, nonfinite)
        self._env_buffer = getattr(env, "copy", True) is False  # obs the env will overwrite
        self._obs_shape, self._obs_dtype = (n, *self.layout.shape), self.layout.dtype
        action_space = env.single_action_space
        self._action_shape = (n, *action_space.shape)
        self._action_dtype = np.dtype(action_space.dtype)
        # The actor picks actions 0..n-1; a Discrete(start=s) env takes s..s+n-1 (and a
        # MultiDiscrete one its per-dimension starts).
        self._action_start = action_offset(action_space)
        self.step_count, self.episodes, self.dropped = 0, 0, 0
        self.obs: np.ndarray | None = None  # None until the first reset
        self.keys: np.ndarray | None = None
        self.pending_reset = np.zeros(n, dtype=bool)
        self.episode_return = np.zeros(n)
        self.episode_length = np.zeros(n, dtype=np.int64)
        self.episode_score = np.zeros(n)
        self.has_score = False
        self.episode_index = np.arange(n)
        self.episodes_started = n

    def _encode(self, raw: Any) -> np.ndarray:
        """The env's observations encoded, in an array of the collector's own (a vector env
        built with ``copy=False`` hands out its buffer, which its next step overwrites)."""
        obs = self.layout.encode(raw)
        return obs.copy() if obs is raw and self._env_buffer else obs

    @property
    def at_episode_boundary(self) -> bool:
        """Every env's episode just ended (what an exact checkpoint waits for)."""
        return bool(self.pending_reset.all())

    def start(self) -> None:
        """Reset the envs on first use; reset the ones that finished before a save."""
        if self.obs is None:
            obs, info = self.env.reset(seed=self.seed)
            if self._recurrent:
                self.actor.reset_state(None)
            self.obs = self._encode(obs)
            self.keys = self._keys(info, np.ones(self.num_envs, dtype=bool))
        elif self.pending_reset.any():
            self.reset_finished()

    def step(self) -> StepOutcome:
        """One vector step: act, step the env, hand out transitions, close episodes.

        Finished envs are reset by ``reset_finished`` (the trainer calls it after its
        callbacks have seen the step).

        Returns:
            What the step did.

        Raises:
            NonFiniteError: On a non-finite reward or observation when ``nonfinite`` is "raise".
            ValueError: If ``key_info`` is set and a reset info lacks the field.
        """
        random_mask = self.actor.random_env_mask(self.episode_index)
        state = self.actor.recurrent_state(self.num_envs) if self._recurrent else None
        actions = self.actor.act(self.obs, self.step_count, random_mask)
        env_actions = actions if self._action_start is None else actions + self._action_start
        raw, reward, terminated, truncated, info = self.env.step(env_actions)
        next_obs = self._encode(raw)
        done = terminated | truncated
        keep = self.checks.keep(reward, next_obs, self.step_count)
        if keep is not None:  # drop mode: cut those envs' episodes, store the rest
            done, truncated = done | ~keep, truncated | ~keep
            self.dropped += int((~keep).sum())
        step = (self.obs, actions, reward, next_obs, terminated, truncated)
        self._hand_out(step, info, keep, state)
        if keep is None:
            kept, kept_reward = self.num_envs, reward
            self.episode_length += 1
        else:
            kept, kept_reward = int(keep.sum()), np.where(keep, reward, 0.0)
            self.episode_length += keep
        self.episode_return += kept_reward
        if self.score_info is not None and self.score_info in info:
            self.has_score = True
            self.episode_score += info_column(info, self.score_info, self.num_envs, 0.0)
        self.step_count += kept
        records = []
        if np.count_nonzero(done):  # what any() says, without its Python wrapper
            records = self._finish(done, random_mask)
        self.obs, self.pending_reset = next_obs, done
        # The rewards kept are finite: Python's max of a few floats, without numpy's dispatch.
        largest = float(max(map(abs, np.asarray(kept_reward).tolist())))
        if self.checks.events:  # an absurd observation reported
            return StepOutcome(kept, records, largest, done, events=self.checks.take_events())
        return StepOutcome(kept, records, largest, done)

    def _hand_out(
        self, step: tuple[Any, ...], info: dict[str, Any], keep: Any, state: Any = None
    ) -> None:
        sink = self.sink
        if state is None and self.key_info is None and not self.flag_infos and keep is None:
            rows = plain_rows(
                self.accumulator, step, self._obs_shape, self._obs_dtype,
                self._action_shape, self._action_dtype,
            )  # fmt: skip
            if rows is not None:
                if rows.rows:
                    sink.extend(rows)
                return
        if self._unreported:
            self._unreported.difference_update(info.keys())
        flags = {name: info_column(info, name, self.num_envs, False) for name in self.flag_infos}
        obs, actions, reward, next_obs, terminated, truncated = step
        if keep is not None:
            shape = (self.num_envs,) + (1,) * (next_obs.ndim - 1)
            next_obs = np.where(keep.reshape(shape), next_obs, obs)
            reward = np.where(keep, reward, 0.0)
        transitions = self.accumulator.add(
            obs, actions, np.asarray(reward, dtype=np.float64), next_obs,
            np.asarray(terminated, dtype=bool), np.asarray(truncated, dtype=bool),
            key=self.keys, flags=flags or None, env_mask=keep,
        )  # fmt: skip
        if transitions is not None and state is not None and self.accumulator.n_step == 1:
            transitions["state"] = state[transitions["env_id"]]
        if transitions is not None:
            sink.extend(transitions)

    def close(self) -> None:
        """Close the env (its worker processes, for an async vector env)."""
        self.env.close()

    def final_rows(self) -> list[tuple[str, dict[str, Any]]]:
        """No rows: a collector writes no log of its own."""
        return []

    def reset_finished(self) -> None:
        """Reset the envs whose episode ended on the last step."""
        mask = self.pending_reset
        obs, info = self.env.reset(options={"reset_mask": mask})
        if self._recurrent:
            self.actor.reset_state(mask)
        self.obs = self._encode(obs)
        self.keys = self._keys(info, mask)
        self.pending_reset = np.zeros(self.num_envs, dtype=bool)

    def _keys(self, info: dict[str, Any], fresh: np.ndarray) -> np.ndarray | None:
        name = self.key_info
        if name is None:
            return None
        new = info_column(info, name, self.num_envs, None)
        if None in new[fresh]:
            raise ValueError(f"key_info: the env's reset info has no {name!r} field to route on")
        return new if self.keys is None else np.where(fresh, new, self.keys)

    def _finish(self, done: np.ndarray, random_mask: np.ndarray | None) -> list[EpisodeRecord]:
        if self.episodes == 0 and self._unreported:
            self._warn_unreported()
        records = []
        epsilon = self.actor.epsilon(self.step_count)
        for env_index in np.flatnonzero(done):
            records.append(
                EpisodeRecord(
                    episode=self.episodes,
                    step=self.step_count,
                    episode_return=float(self.episode_return[env_index]),
                    length=int(self.episode_length[env_index]),
                    epsilon=epsilon,
                    random=bool(random_mask[env_index]) if random_mask is not None else False,
                    key=None if self.keys is None else self.keys[env_index],
                    score=float(self.episode_score[env_index]) if self.has_score else None,
                )
            )
            self.episodes += 1
            self.episode_return[env_index] = 0.0
            self.episode_length[env_index] = 0
            self.episode_score[env_index] = 0.0
            self.episode_index[env_index] = self.episodes_started
            self.episodes_started += 1
        return records

    def _warn_unreported(self) -> None:
        """Warn once, when the first episode ends, of the flag fields no step info held: a
        partition routed on one of them (``route: flag:NAME``) would stay empty."""
        names = ", ".join(sorted(self._unreported))
        try:
            spec = self.env.spec or self.env.get_attr("spec")[0]
        except (AttributeError, IndexError):  # a vector env that cannot say
            spec = None
        env_id = spec.id if spec is not None else "the env"
        warnings.warn(
            f"no step info of {env_id}'s first episode held {names}: a replay partition routed "
            f"on it (route flag:NAME) stays empty unless the env reports it (the death presets "
            f"are for the MinAtar and ALE pipelines, which add life_lost)",
            stacklevel=3,
        )

    # ------------------------------------------------------------------ state
    def _env_rngs(self) -> list[np.random.Generator] | None:
        """The envs' generators (copies from async workers), or None if the env hides them."""
        try:
            rngs = list(self.env.get_attr("np_random"))
        except (AttributeError, NotImplementedError):
            return None
        return rngs if all(isinstance(r, np.random.Generator) for r in rngs) else None

    def state_dict(self) -> dict[str, Any]:
        """Counters, per-env episode state, the accumulator's windows, the envs' random state."""
        rngs = self._env_rngs()
        return {
            "step_count": self.step_count,
            "episodes": self.episodes,
            "dropped": self.dropped,
            "obs": self.obs,
            "keys": self.keys,
            "pending_reset": self.pending_reset,
            "episode_return": self.episode_return,
            "episode_length": self.episode_length,
            "episode_score": self.episode_score,
            "has_score": self.has_score,
            "episode_index": self.episode_index,
            "episodes_started": self.episodes_started,
            "accumulator": self.accumulator.state_dict(),
            "checks": self.checks.state_dict(),
            "env_rngs": None if rngs is None else [r.bit_generator.state for r in rngs],
        }

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()``; envs are reset on the next ``start()``.

        Envs whose episode was finished at save time continue exactly (their random state is
        restored before their reset). An env caught mid-episode cannot be restored (the
        simulator state is not saved): its episode is cut as a truncation and it starts anew.

        Args:
            saved: What ``state_dict()`` returned.
        """
        self.step_count, self.episodes = int(saved["step_count"]), int(saved["episodes"])
        self.dropped = int(saved["dropped"])
        self.obs, self.keys = saved["obs"], saved["keys"]
        self.episode_return = saved["episode_return"]
        self.episode_length = saved["episode_length"]
        self.episode_score = saved["episode_score"]
        self.has_score = bool(saved["has_score"])
        self.episode_index = saved["episode_index"]
        self.episodes_started = int(saved["episodes_started"])
        self.accumulator.load_state_dict(saved["accumulator"])
        self.checks.load_state_dict(saved.get("checks", {}))
        rngs = self._env_rngs()
        if rngs is not None and saved["env_rngs"] is not None:
            for rng, state in zip(rngs, saved["env_rngs"], strict=True):
                rng.bit_generator.state = state
            self.env.set_attr("np_random", rngs)  # async workers hold their own copies
        pending = np.asarray(saved["pending_reset"], dtype=bool)
        if not pending.all():
            self._cut_episodes(~pending)
        self.pending_reset = np.ones(self.num_envs, dtype=bool)

    def _cut_episodes(self, mask: np.ndarray) -> None:
        """End the episodes of ``mask``'s envs here as truncations (flushes n-step windows)."""
        n = self.num_envs
        flags = {name: np.zeros(n, bool) for name in self.flag_infos}
        action = np.zeros(self._action_shape, dtype=self._action_dtype)
        none = np.zeros(n, dtype=bool)
        transitions = self.accumulator.add(
            self.obs, action, np.zeros(n), self.obs, none, none,
            key=self.keys, flags=flags or None, env_mask=none,
        )  # fmt: skip
        if transitions is not None:
            self.sink.extend(transitions)
        self.episode_return[mask] = 0.0
        self.episode_length[mask] = 0
        self.episode_score[mask] = 0.0
