"""The training loop: a gymnasium vector env drives an agent; callbacks watch and steer."""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from dqnlib.agent import DQNAgent, UpdateStats
from dqnlib.callbacks import Callback, EvalResult, crossed
from dqnlib.run_log import RunLogger


@dataclass
class TrainState:
    """Counters of a run; callbacks may set ``stop`` or clear ``learning``."""

    step: int = 0
    """Env transitions collected (summed over parallel envs)."""
    episodes: int = 0
    """Training episodes finished."""
    learning: bool = True
    """Whether gradient updates run."""
    stop: bool = False
    """Set to end the loop after the current step."""
    train_seconds: float = 0.0
    """Wall-clock seconds spent in the loop, evaluation excluded."""
    eval_seconds: float = 0.0
    """Wall-clock seconds spent evaluating."""
    next_update_step: int = 0
    """Env step at which the next update phase is due."""
    dropped: int = 0
    """Transitions dropped for a non-finite reward or observation."""
    max_abs_reward: float = 0.0
    """Largest |reward| seen so far (the divergence guard's reward scale)."""
    stop_reason: str | None = None
    """Why a callback stopped the run early (e.g. divergence), if it says."""


@dataclass(frozen=True)
class EpisodeRecord:
    """A finished training episode, as written to episodes.csv."""

    episode: int
    step: int
    ret: float
    length: int
    epsilon: float
    random: bool
    key: Any = None
    extra: dict[str, Any] = field(default_factory=dict)
    score: float | None = None


@dataclass(frozen=True)
class LoopSettings:
    """When to learn: after ``learning_starts`` steps, ``gradient_steps`` every ``train_every``."""

    total_steps: int
    learning_starts: int = 1_000
    train_every: int = 1
    gradient_steps: int = 1
    log_every_updates: int = 100
    key_info: str | None = None
    """Info field read at each episode start as the replay's partition key (e.g. start_mode)."""
    flag_infos: tuple[str, ...] = ()
    """Info fields passed to the replay as per-step boolean flags (e.g. life_lost)."""
    score_info: str | None = "raw_reward"
    """Info field summed per episode as its ``score`` when the env reports it (e.g. the raw game
    score under the thesis' +1/-1 reward); episodes without it log no score."""
    nonfinite: Literal["raise", "drop"] = "raise"
    """A NaN/inf reward or observation: raise naming the step and field, or drop it (counted)."""

    def __post_init__(self) -> None:
        for name in ("total_steps", "train_every", "gradient_steps", "log_every_updates"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if self.nonfinite not in ("raise", "drop"):
            raise ValueError(f"nonfinite must be 'raise' or 'drop', got {self.nonfinite!r}")


def _info_column(info: dict[str, Any], name: str, num_envs: int, fill: Any) -> np.ndarray:
    """One per-env field of a vector env's info dict, ``fill`` where the env did not report it."""
    if name not in info:
        return np.full(num_envs, fill)
    values = np.asarray(info[name])
    mask = info.get(f"_{name}")
    if mask is None:
        return values
    return np.where(mask, values, fill)


class NonFiniteError(ValueError):
    """The environment returned a NaN or infinite reward or observation."""


def _nonfinite_rows(reward: np.ndarray, next_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-env masks of non-finite rewards and non-finite observations."""
    bad_reward = ~np.isfinite(reward)
    if np.issubdtype(next_obs.dtype, np.floating):
        bad_obs = ~np.isfinite(next_obs).reshape(len(next_obs), -1).all(axis=1)
    else:
        bad_obs = np.zeros(len(next_obs), dtype=bool)
    return bad_reward, bad_obs


class Trainer:
    """Runs ``agent`` on the vector env ``env`` for ``settings.total_steps`` transitions.

    The vector env must not reset itself (``autoreset_mode=DISABLED``, as
    ``dqnlib.build.make_vec_env`` makes it): the step that ends an episode returns the true
    final observation, which is stored (a truncated episode is bootstrapped from it), then the
    loop resets just the finished envs. ``run()`` may be called again to continue.
    """

    def __init__(
        self,
        agent: DQNAgent,
        env: gym.vector.VectorEnv,
        settings: LoopSettings,
        *,
        callbacks: Sequence[Callback] = (),
        logger: RunLogger | None = None,
        seed: int | None = 0,
        progress: bool | None = None,
    ) -> None:
        if not isinstance(env, gym.vector.VectorEnv):
            raise TypeError(f"env must be a gymnasium.vector.VectorEnv, got {type(env).__name__}")
        mode = env.metadata.get("autoreset_mode")
        if mode != gym.vector.AutoresetMode.DISABLED:
            raise ValueError(
                f"env autoreset_mode must be AutoresetMode.DISABLED (the loop resets finished "
                f"envs itself), got {mode}; build it with dqnlib.build.make_vec_env"
            )
        self.agent = agent
        self.env = env
        self.settings = settings
        self.callbacks = list(callbacks)
        self.logger = logger
        self.seed = seed
        self.progress = sys.stderr.isatty() if progress is None else progress
        self.num_envs = env.num_envs
        self.state = TrainState(next_update_step=max(settings.learning_starts, 1))
        # Per-env episode state; `obs is None` until the first reset.
        self.obs: np.ndarray | None = None
        self.keys: np.ndarray | None = None
        self.pending_reset = np.zeros(self.num_envs, dtype=bool)
        self.episode_return = np.zeros(self.num_envs)
        self.episode_length = np.zeros(self.num_envs, dtype=np.int64)
        self.episode_score = np.zeros(self.num_envs)
        self.has_score = False
        self.episode_index = np.arange(self.num_envs)
        self.episodes_started = self.num_envs
        self.last_stats: UpdateStats | None = None
        """Stats of the latest logged update (every ``log_every_updates``), for callbacks."""

    # ------------------------------------------------------------------ hooks
    def record_eval(self, result: EvalResult) -> None:
        """Log an evaluation and pass it to every callback (called by ``EvalCallback``)."""
        self.state.eval_seconds += result.seconds
        if self.logger is not None:
            self.logger.log(
                "eval",
                {
                    "step": result.step,
                    "mean_return": result.mean,
                    "std_return": result.std,
                    "min_return": min(result.returns),
                    "max_return": max(result.returns),
                    "episodes": len(result.returns),
                    "train_seconds": self.state.train_seconds,
                },
            )
        for callback in self.callbacks:
            callback.on_eval(self, result)

    # ------------------------------------------------------------------- loop
    def run(self) -> TrainState:
        """Train until ``total_steps`` transitions or a callback stops the run."""
        s, state, agent = self.settings, self.state, self.agent
        if self.obs is None:
            self.obs, info = self.env.reset(seed=self.seed)
            self.keys = self._keys(info, None, np.ones(self.num_envs, dtype=bool))
        elif self.pending_reset.any():
            self._reset_finished()
        for callback in self.callbacks:
            callback.on_training_start(self)
        bar = tqdm(total=s.total_steps, initial=state.step, disable=not self.progress, unit="step")
        clock = time.perf_counter()
        while state.step < s.total_steps and not state.stop:
            exploration = agent.exploration
            random_mask = exploration.random_env_mask(self.episode_index) if exploration else None
            actions = agent.act(self.obs, state.step, random_mask)
            next_obs, reward, terminated, truncated, info = self.env.step(actions)
            done = terminated | truncated
            keep = self._check_finite(reward, next_obs)
            if keep is not None:  # drop mode: cut those envs' episodes, store the rest
                done = done | ~keep
                truncated = truncated | ~keep
            flags = {name: _info_column(info, name, self.num_envs, False) for name in s.flag_infos}
            agent.replay.add(
                self.obs, actions, reward, next_obs, terminated, truncated,
                key=self.keys, flags=flags or None, env_mask=keep,
            )  # fmt: skip
            kept_reward = reward if keep is None else np.where(keep, reward, 0.0)
            state.max_abs_reward = max(state.max_abs_reward, float(np.abs(kept_reward).max()))
            n_kept = self.num_envs if keep is None else int(keep.sum())
            self.episode_return += kept_reward
            self.episode_length += 1 if keep is None else keep
            if s.score_info is not None and s.score_info in info:
                self.has_score = True
                self.episode_score += _info_column(info, s.score_info, self.num_envs, 0.0)
            previous_step = state.step
            state.step += n_kept
            if done.any():
                self._finish_episodes(done, random_mask)
            if state.learning:
                self._learn()
            self.obs = next_obs
            self.pending_reset = done
            state.train_seconds += time.perf_counter() - clock
            for callback in self.callbacks:
                callback.on_step(self)
            clock = time.perf_counter()
            if done.any():
                self._reset_finished()
            if self.progress and crossed(previous_step, state.step, 1000):
                bar.update(state.step - bar.n)
                bar.set_postfix(episodes=state.episodes, eps=f"{self._epsilon():.3f}")
        state.train_seconds += time.perf_counter() - clock
        bar.close()
        for callback in self.callbacks:
            callback.on_training_end(self)
        if self.logger is not None:
            self.logger.flush()
        return state

    def _keys(self, info: dict[str, Any], keys: np.ndarray | None, fresh: np.ndarray) -> Any:
        name = self.settings.key_info
        if name is None:
            return None
        new = _info_column(info, name, self.num_envs, None)
        if None in new[fresh]:
            raise ValueError(f"key_info: the env's reset info has no {name!r} field to route on")
        return new if keys is None else np.where(fresh, new, keys)

    def _reset_finished(self) -> None:
        mask = self.pending_reset
        obs, info = self.env.reset(options={"reset_mask": mask})
        self.obs = obs
        self.keys = self._keys(info, self.keys, mask)
        self.pending_reset = np.zeros(self.num_envs, dtype=bool)

    def _check_finite(self, reward: np.ndarray, next_obs: np.ndarray) -> np.ndarray | None:
        """None when every transition is finite; else raise, or (drop mode) a keep-mask."""
        bad_reward, bad_obs = _nonfinite_rows(reward, next_obs)
        if not (bad_reward.any() or bad_obs.any()):
            return None
        env = int(np.flatnonzero(bad_reward | bad_obs)[0])
        field_name = "reward" if bad_reward[env] else "observation"
        if self.settings.nonfinite == "raise":
            raise NonFiniteError(
                f"env {env} returned a non-finite {field_name} at env step {self.state.step} "
                f"(reward {reward[env]!r}); set train.nonfinite='drop' to skip such transitions"
            )
        keep = ~(bad_reward | bad_obs)
        self.state.dropped += int((~keep).sum())
        return keep

    def _epsilon(self) -> float:
        exploration = self.agent.exploration
        return float(exploration.epsilon(self.state.step)) if exploration is not None else 0.0

    def _learn(self) -> None:
        s, state, agent = self.settings, self.state, self.agent
        while state.step >= state.next_update_step:
            state.next_update_step += s.train_every
            for _ in range(s.gradient_steps):
                log_now = (agent.num_updates + 1) % s.log_every_updates == 0
                stats = agent.update(state.step, with_stats=log_now)
                if stats is not None:
                    self.last_stats = stats
                    if self.logger is not None:
                        row = {"update": agent.num_updates, "step": state.step}
                        row.update(stats.__dict__)
                        self.logger.log("updates", row)

    def _finish_episodes(self, done: np.ndarray, random_mask: np.ndarray | None) -> None:
        state = self.state
        extra = {f"fill_{k}": v for k, v in self.agent.replay.fill_levels().items()}
        for env_index in np.flatnonzero(done):
            record = EpisodeRecord(
                episode=state.episodes,
                step=state.step,
                ret=float(self.episode_return[env_index]),
                length=int(self.episode_length[env_index]),
                epsilon=self._epsilon(),
                random=bool(random_mask[env_index]) if random_mask is not None else False,
                key=None if self.keys is None else self.keys[env_index],
                extra=extra,
                score=float(self.episode_score[env_index]) if self.has_score else None,
            )
            state.episodes += 1
            if self.logger is not None:
                self.logger.log("episodes", self._episode_row(record))
            for callback in self.callbacks:
                callback.on_episode_end(self, record)
            self.episode_return[env_index] = 0.0
            self.episode_length[env_index] = 0
            self.episode_score[env_index] = 0.0
            self.episode_index[env_index] = self.episodes_started
            self.episodes_started += 1

    def _episode_row(self, record: EpisodeRecord) -> dict[str, Any]:
        row = {
            "episode": record.episode,
            "step": record.step,
            "return": record.ret,
            "length": record.length,
            "epsilon": record.epsilon,
            "random": record.random,
            "wall_time": self.state.train_seconds,
            "dropped": self.state.dropped,
        }
        if record.key is not None:
            row["key"] = record.key
        if record.score is not None:
            row["score"] = record.score
        row.update(record.extra)
        return row

    # ------------------------------------------------------------------ state
    def _env_rngs(self) -> list[np.random.Generator] | None:
        envs = getattr(self.env, "envs", None)  # SyncVectorEnv exposes its sub-envs
        return None if envs is None else [e.unwrapped.np_random for e in envs]

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue: agent (networks, optimizer, replay, exploration),
        counters, per-env episode state, the envs' random states, callbacks and log positions."""
        if self.logger is not None:
            self.logger.flush()
        rngs = self._env_rngs()
        return {
            "agent": self.agent.state_dict(),
            "state": dataclasses.asdict(self.state),
            "obs": self.obs,
            "keys": self.keys,
            "pending_reset": self.pending_reset,
            "episode_return": self.episode_return,
            "episode_length": self.episode_length,
            "episode_score": self.episode_score,
            "has_score": self.has_score,
            "episode_index": self.episode_index,
            "episodes_started": self.episodes_started,
            "env_rngs": None if rngs is None else [r.bit_generator.state for r in rngs],
            "callbacks": [callback.state_dict() for callback in self.callbacks],
            "logger": None if self.logger is None else self.logger.state_dict(),
        }

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()``; the next ``run()`` continues the run.

        Envs whose episode was finished at save time continue exactly (their random state is
        restored before their reset). An env caught mid-episode cannot be restored (the
        simulator state is not saved): its episode is cut as a truncation and it starts anew.
        """
        if len(saved["callbacks"]) != len(self.callbacks):
            raise ValueError(
                f"checkpoint has {len(saved['callbacks'])} callback states, "
                f"this trainer has {len(self.callbacks)} callbacks"
            )
        self.agent.load_state_dict(saved["agent"])
        self.state = TrainState(**saved["state"])
        self.obs = saved["obs"]
        self.keys = saved["keys"]
        self.episode_return = saved["episode_return"]
        self.episode_length = saved["episode_length"]
        self.episode_score = saved["episode_score"]
        self.has_score = bool(saved["has_score"])
        self.episode_index = saved["episode_index"]
        self.episodes_started = int(saved["episodes_started"])
        for callback, state in zip(self.callbacks, saved["callbacks"], strict=True):
            callback.load_state_dict(state)
        if self.logger is not None and saved["logger"] is not None:
            self.logger.load_state_dict(saved["logger"])
        rngs = self._env_rngs()
        if rngs is not None and saved["env_rngs"] is not None:
            for rng, state in zip(rngs, saved["env_rngs"], strict=True):
                rng.bit_generator.state = state
        pending = np.asarray(saved["pending_reset"], dtype=bool)
        if not pending.all():
            self._cut_episodes(~pending)
        self.pending_reset = np.ones(self.num_envs, dtype=bool)

    def _cut_episodes(self, mask: np.ndarray) -> None:
        """End the episodes of ``mask``'s envs here as truncations (flushes n-step windows)."""
        zeros = np.zeros(self.num_envs)
        flags = {name: np.zeros(self.num_envs, bool) for name in self.settings.flag_infos}
        action = np.zeros(self.num_envs, dtype=np.int64)
        self.agent.replay.add(
            self.obs, action, zeros, self.obs, zeros.astype(bool), zeros.astype(bool),
            key=self.keys, flags=flags or None, env_mask=np.zeros(self.num_envs, dtype=bool),
        )  # fmt: skip
        self.episode_return[mask] = 0.0
        self.episode_length[mask] = 0
        self.episode_score[mask] = 0.0
