"""The training loop: a collector feeds a replay, a learner turns what was collected into the
agent's gradient steps, callbacks watch.

The trainer calls ``learner.learn(trainer)`` after every collector step while learning is on.
``ReplayLearner`` is DQN's shape (updates from a replay on a fixed schedule);
``dqnlib.training.rollout.RolloutLearner`` is PQN's (epochs over each finished rollout).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
from tqdm import tqdm

from dqnlib.agents import DQNAgent, UpdateStats
from dqnlib.collector import Collector, EpisodeRecord
from dqnlib.config import Config, TrainConfig
from dqnlib.replay import Replay
from dqnlib.run.log import RunLogger
from dqnlib.training.callbacks import EvalResult, TrainerCallback, crossed

#: The state layout this version writes into checkpoints (0.1.0 wrote none).
STATE_VERSION = "0.2.0"


@dataclass
class TrainState:
    """Counters of a run; callbacks may set ``stop`` or clear ``learning``.

    Args:
        step: Env transitions collected.
        episodes: Training episodes finished.
        learning: Whether gradient updates run.
        stop: Whether the loop ends after the current step.
        train_seconds: Wall-clock seconds in the loop, evaluation excluded.
        eval_seconds: Wall-clock seconds evaluating.
        next_update_step: The env step the next update phase is due at.
        dropped: Transitions dropped as non-finite.
        max_abs_reward: The largest |reward| seen so far.
        stop_reason: Why a callback stopped the run, or None.
    """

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
    """Largest |reward| seen so far (the divergence guard keeps its own robust scale,
    ``RewardScale``)."""
    stop_reason: str | None = None
    """Why a callback stopped the run early (e.g. divergence), if it says."""


# ---------------------------------------------------------------- learners
@runtime_checkable
class Learner(Protocol):
    """``learn(trainer)``: take the gradient steps due after the latest collector step.

    ``replay_for(observation_space, action_space, num_envs, seed)``: the sink the learner
    needs the collector to fill (None: the config's replay). A learner keeps no state of its
    own: what must survive a checkpoint lives in the trainer's replay and counters.
    """

    def learn(self, trainer: Trainer) -> None:
        """Take the gradient steps due after the latest collector step.

        Args:
            trainer: The trainer (its agent, replay, settings and state).
        """
        ...

    def replay_for(
        self, observation_space: gym.Space, action_space: gym.Space, num_envs: int, seed: int
    ) -> Replay | None:
        """The sink the collector should fill for this learner.

        Args:
            observation_space: The env's single observation space.
            action_space: The env's single action space.
            num_envs: The number of parallel envs.
            seed: The run's seed.

        Returns:
            The sink, or None for the config's replay.
        """
        ...


class ReplayLearner:
    """After ``learning_starts`` env steps, ``gradient_steps`` updates (``agent.update``:
    sample, learn, priorities) every ``train_every`` env steps (``TrainConfig``); every
    ``log_every_updates``-th update is logged. Learns branching (MultiDiscrete) agents."""

    branching = True

    def learn(self, trainer: Trainer) -> None:
        """Run the update phases due at ``trainer.state.step``.

        Args:
            trainer: The trainer.
        """
        s, state, agent = trainer.settings, trainer.state, trainer.agent
        while state.step >= state.next_update_step:
            state.next_update_step += s.train_every
            for _ in range(s.gradient_steps):
                log_now = (agent.num_updates + 1) % s.log_every_updates == 0
                trainer.record_update(agent.update(state.step, with_stats=log_now))

    def replay_for(
        self, observation_space: Any, action_space: Any, num_envs: int, seed: int
    ) -> None:
        """None: the config's replay.

        Args:
            observation_space: Ignored.
            action_space: Ignored.
            num_envs: Ignored.
            seed: Ignored.
        """
        return None

    def __repr__(self) -> str:
        return "ReplayLearner()"


class TrainerRecords:
    """What every trainer writes to its run's logs and tells its callbacks: evaluations,
    logged updates, events and finished episodes (``Trainer`` and the distributed trainer
    share it). Needs ``state``, ``logger``, ``callbacks`` and ``agent``."""

    state: TrainState
    logger: RunLogger | None
    callbacks: list[TrainerCallback]
    agent: DQNAgent
    last_stats: UpdateStats | None = None

    def record_eval(self, result: EvalResult) -> None:
        """Log an evaluation and pass it to every callback (the event ``EvalCallback`` sends).

        Args:
            result: The evaluation.
        """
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

    def record_update(self, stats: UpdateStats | None) -> None:
        """Keep a logged update's stats (``last_stats``) and write its updates.csv row; None
        (an update that was not logged) does nothing.

        Args:
            stats: The update's stats, or None.
        """
        if stats is None:
            return
        self.last_stats = stats
        if self.logger is not None:
            row = {"update": self.agent.num_updates, "step": self.state.step, **stats.row()}
            self.logger.log("updates", row)

    def record_event(self, kind: str, **fields: Any) -> None:
        """Write one row to events.csv (divergence, outlier rewards, resumes...).

        Args:
            kind: The event's kind (e.g. "divergence").
            **fields: Further columns of the row.
        """
        if self.logger is not None:
            self.logger.log("events", {"kind": kind, "step": self.state.step, **fields})

    def _episode_end(self, record: EpisodeRecord) -> None:
        self.state.episodes += 1
        if self.logger is not None:
            row = record.row()
            row.update(wall_time=self.state.train_seconds, dropped=self.state.dropped)
            self.logger.log("episodes", row)
        for callback in self.callbacks:
            callback.on_episode_end(self, record)


class Trainer(TrainerRecords):
    """Runs ``collector`` into ``replay`` and ``agent.learn`` on its batches for
    ``settings.total_steps`` env steps; ``run()`` may be called again to continue.

    ``replay`` defaults to ``agent.replay`` (which ``agent.update()`` samples from);
    ``learner`` (default ``ReplayLearner``: updates on ``settings``' schedule) decides when and
    how the collected transitions become gradient steps.

    Args:
        agent: The agent that acts and learns.
        collector: The collector that steps the env with ``agent`` into ``replay``.
        settings: The loop's schedule.
        replay: The memory the collector fills; None: ``agent.replay``.
        callbacks: Hooks called during the run (each with the ``TrainerCallback`` methods).
        logger: Where the CSV logs go; None: no logs.
        progress: Whether to show a progress bar; None: when stderr is a terminal.
        learner: When and how collected transitions become gradient steps; None:
            ``ReplayLearner()``.
        config: The resolved ``Config`` the trainer runs (``dqnlib.build_trainer`` passes it);
            None for a trainer put together by hand.

    Raises:
        TypeError: If ``collector`` is not a ``Collector``, or ``learner`` or a callback lacks its
            methods.
        ValueError: If neither the trainer nor the agent has a replay.
    """

    def __init__(
        self,
        agent: DQNAgent,
        collector: Collector,
        settings: TrainConfig,
        *,
        replay: Replay | None = None,
        callbacks: Sequence[TrainerCallback] = (),
        logger: RunLogger | None = None,
        progress: bool | None = None,
        learner: Learner | None = None,
        config: Config | None = None,
    ) -> None:
        if not isinstance(collector, Collector):
            raise TypeError(f"collector must be a Collector, got {type(collector).__name__}")
        self.agent = agent
        self.collector = collector
        self.replay = agent.replay if replay is None else replay
        if self.replay is None:
            raise ValueError("the trainer needs a replay: give one to the agent or the trainer")
        self.settings = settings
        self.learner = ReplayLearner() if learner is None else learner
        if not isinstance(self.learner, Learner):
            raise TypeError(f"learner {self.learner!r} lacks learn(trainer) and replay_for(...)")
        self.callbacks = list(callbacks)
        for callback in self.callbacks:
            if not isinstance(callback, TrainerCallback):
                raise TypeError(
                    f"callback {callback!r} lacks the TrainerCallback hooks: subclass "
                    "dqnlib.training.callbacks.Callback"
                )
        self.logger = logger
        self.progress = sys.stderr.isatty() if progress is None else progress
        self.state = TrainState(next_update_step=max(settings.learning_starts, 1))
        self.last_stats: UpdateStats | None = None
        """Stats of the latest logged update (every ``log_every_updates``), for callbacks."""
        self.last_max_abs_reward = 0.0
        """The largest |reward| of the latest vector step (kept transitions only)."""
        self.config = config
        """The resolved ``Config`` when built by ``dqnlib.build_trainer`` (else None)."""

    @property
    def env(self) -> gym.vector.VectorEnv:
        """The collector's vector env."""
        return self.collector.env

    # ------------------------------------------------------------------- loop
    def run(self) -> TrainState:
        """Train until ``total_steps`` transitions or a callback stops the run."""
        s, state, collector = self.settings, self.state, self.collector
        collector.start()
        for callback in self.callbacks:
            callback.on_training_start(self)
        bar = tqdm(total=s.total_steps, initial=state.step, disable=not self.progress, unit="step")
        schedule_lr = getattr(self.agent, "schedule_learning_rate", None)
        clock = time.perf_counter()
        while state.step < s.total_steps and not state.stop:
            outcome = collector.step(self._fill_levels)
            previous_step = state.step
            state.step = collector.step_count
            state.dropped = collector.dropped
            state.max_abs_reward = max(state.max_abs_reward, outcome.max_abs_reward)
            self.last_max_abs_reward = outcome.max_abs_reward
            for record in outcome.episodes:
                self._episode_end(record)
            if state.learning:
                if schedule_lr is not None:
                    schedule_lr(state.step)
                self.learner.learn(self)
            state.train_seconds += time.perf_counter() - clock
            for callback in self.callbacks:
                callback.on_step(self)
            clock = time.perf_counter()
            if outcome.episodes:
                collector.reset_finished()
            if self.progress and crossed(previous_step, state.step, 1000):
                bar.update(state.step - bar.n)
                epsilon = self.agent.epsilon(state.step)
                bar.set_postfix(episodes=state.episodes, eps=f"{epsilon:.3f}")
        state.train_seconds += time.perf_counter() - clock
        bar.close()
        for callback in self.callbacks:
            callback.on_training_end(self)
        if self.logger is not None:
            self.logger.flush()
        return state

    def _fill_levels(self) -> dict[str, int]:
        return {f"fill_{k}": v for k, v in self.replay.fill_levels().items()}

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue: agent (networks, optimizer, exploration, torch's
        random state), replay, collector (episodes, n-step windows, env random states),
        counters, callbacks and log positions."""
        if self.logger is not None:
            self.logger.flush()
        return {
            "version": STATE_VERSION,
            "agent": self.agent.state_dict(),
            "replay": self.replay.state_dict(),
            "collector": self.collector.state_dict(),
            "state": dataclasses.asdict(self.state),
            "callbacks": [callback.state_dict() for callback in self.callbacks],
            "logger": None if self.logger is None else self.logger.state_dict(),
        }

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()``; the next ``run()`` continues the run.

        Args:
            saved: What ``state_dict()`` returned.

        Raises:
            ValueError: If the checkpoint's layout version differs or it holds another number of
                callbacks.
        """
        version = saved.get("version")
        if version != STATE_VERSION:
            raise ValueError(
                f"the checkpoint was written by dqnlib {version or '0.1.0'}, whose checkpoint "
                f"layout this version ({STATE_VERSION}) does not read: finish that run with "
                f"the version that wrote it, or start a new run"
            )
        if len(saved["callbacks"]) != len(self.callbacks):
            raise ValueError(
                f"the checkpoint holds the state of {len(saved['callbacks'])} callbacks but this "
                f"trainer has {len(self.callbacks)}: pass the same callbacks as the run had"
            )
        self.agent.load_state_dict(saved["agent"])
        self.replay.load_state_dict(saved["replay"])
        self.state = TrainState(**saved["state"])
        if (self.state.stop_reason or "").startswith("divergence"):  # continue from healthy
            self.state.stop, self.state.stop_reason = False, None
        for callback, state in zip(self.callbacks, saved["callbacks"], strict=True):
            callback.load_state_dict(state)
        if self.logger is not None and saved["logger"] is not None:
            self.logger.load_state_dict(saved["logger"])
        self.collector.load_state_dict(saved["collector"])
