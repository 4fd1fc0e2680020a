"""The training loop: a gymnasium vector env drives an agent; callbacks watch and steer."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from dqnlib.agent import DQNAgent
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

    def __post_init__(self) -> None:
        for name in ("total_steps", "train_every", "gradient_steps", "log_every_updates"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")


def _info_column(info: dict[str, Any], name: str, num_envs: int, fill: Any) -> np.ndarray:
    """One per-env field of a vector env's info dict, ``fill`` where the env did not report it."""
    if name not in info:
        return np.full(num_envs, fill)
    values = np.asarray(info[name])
    mask = info.get(f"_{name}")
    if mask is None:
        return values
    return np.where(mask, values, fill)


class Trainer:
    """Runs ``agent`` on the vector env ``env`` for ``settings.total_steps`` transitions.

    The vector env must use gymnasium's default ``NEXT_STEP`` autoreset: the step that ends an
    episode returns its true final observation (stored, so a truncated episode is bootstrapped
    from it), and the env's next step is the reset, which is not stored.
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
        mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        if mode != gym.vector.AutoresetMode.NEXT_STEP:
            raise ValueError(f"env autoreset_mode must be NEXT_STEP, got {mode}")
        self.agent = agent
        self.env = env
        self.settings = settings
        self.callbacks = list(callbacks)
        self.logger = logger
        self.seed = seed
        self.progress = sys.stderr.isatty() if progress is None else progress
        self.state = TrainState(next_update_step=max(settings.learning_starts, 1))
        self.num_envs = env.num_envs
        self._episode_index = np.arange(self.num_envs)
        self._episodes_started = self.num_envs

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

    def _random_mask(self) -> np.ndarray | None:
        exploration = self.agent.exploration
        return None if exploration is None else exploration.random_env_mask(self._episode_index)

    # ------------------------------------------------------------------- loop
    def run(self) -> TrainState:
        """Train until ``total_steps`` transitions or a callback stops the run."""
        s, state, agent = self.settings, self.state, self.agent
        obs, info = self.env.reset(seed=self.seed)
        keys = _info_column(info, s.key_info, self.num_envs, None) if s.key_info else None
        ep_return = np.zeros(self.num_envs)
        ep_length = np.zeros(self.num_envs, dtype=np.int64)
        resetting = np.zeros(self.num_envs, dtype=bool)
        random_mask = self._random_mask()
        for callback in self.callbacks:
            callback.on_training_start(self)
        bar = tqdm(total=s.total_steps, disable=not self.progress, unit="step", smoothing=0.05)
        clock = time.perf_counter()
        while state.step < s.total_steps and not state.stop:
            actions = agent.act(obs, state.step, random_mask)
            next_obs, reward, terminated, truncated, info = self.env.step(actions)
            valid = ~resetting
            n_valid = int(valid.sum())
            flags = {name: _info_column(info, name, self.num_envs, False) for name in s.flag_infos}
            agent.replay.add(
                obs, actions, reward, next_obs, terminated, truncated,
                key=keys, flags=flags or None, env_mask=None if n_valid == self.num_envs else valid,
            )  # fmt: skip
            ep_return += np.where(valid, reward, 0.0)
            ep_length += valid
            done = (terminated | truncated) & valid
            previous_step = state.step
            state.step += n_valid
            if done.any():
                self._finish_episodes(done, ep_return, ep_length, keys, random_mask)
            if resetting.any() and s.key_info:
                fresh = _info_column(info, s.key_info, self.num_envs, None)
                keys = np.where(resetting, fresh, keys)
            resetting = done
            if state.learning:
                self._learn()
            obs = next_obs
            state.train_seconds += time.perf_counter() - clock
            for callback in self.callbacks:
                callback.on_step(self)
            clock = time.perf_counter()
            if random_mask is not None and done.any():
                random_mask = self._random_mask()
            if self.progress and crossed(previous_step, state.step, 1000):
                bar.update(state.step - bar.n)
                bar.set_postfix(episodes=state.episodes, eps=f"{self._epsilon():.3f}")
        bar.close()
        for callback in self.callbacks:
            callback.on_training_end(self)
        if self.logger is not None:
            self.logger.flush()
        return state

    def _epsilon(self) -> float:
        exploration = self.agent.exploration
        return float(exploration.epsilon(self.state.step)) if exploration is not None else 0.0

    def _learn(self) -> None:
        s, state, agent = self.settings, self.state, self.agent
        while state.step >= state.next_update_step:
            state.next_update_step += s.train_every
            for _ in range(s.gradient_steps):
                log_now = (agent.num_updates + 1) % s.log_every_updates == 0
                stats = agent.update(state.step, with_stats=log_now and self.logger is not None)
                if stats is not None and self.logger is not None:
                    row = {"update": agent.num_updates, "step": state.step}
                    row.update(stats.__dict__)
                    self.logger.log("updates", row)

    def _finish_episodes(
        self,
        done: np.ndarray,
        ep_return: np.ndarray,
        ep_length: np.ndarray,
        keys: np.ndarray | None,
        random_mask: np.ndarray | None,
    ) -> None:
        state = self.state
        fill = getattr(self.agent.replay, "fill_levels", None)
        extra = {f"fill_{k}": v for k, v in fill().items()} if fill is not None else {}
        for env_index in np.flatnonzero(done):
            record = EpisodeRecord(
                episode=state.episodes,
                step=state.step,
                ret=float(ep_return[env_index]),
                length=int(ep_length[env_index]),
                epsilon=self._epsilon(),
                random=bool(random_mask[env_index]) if random_mask is not None else False,
                key=None if keys is None else keys[env_index],
                extra=extra,
            )
            state.episodes += 1
            if self.logger is not None:
                row = {
                    "episode": record.episode,
                    "step": record.step,
                    "return": record.ret,
                    "length": record.length,
                    "epsilon": record.epsilon,
                    "random": record.random,
                    "wall_time": state.train_seconds,
                }
                if record.key is not None:
                    row["key"] = record.key
                row.update(extra)
                self.logger.log("episodes", row)
            for callback in self.callbacks:
                callback.on_episode_end(self, record)
            ep_return[env_index] = 0.0
            ep_length[env_index] = 0
            self._episode_index[env_index] = self._episodes_started
            self._episodes_started += 1
