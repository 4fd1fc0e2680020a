"""Callbacks: small hooks the training loop calls (evaluation, early stopping, user code)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from dqnlib.config.running import EarlyStopConfig
from dqnlib.evaluation import evaluate
from dqnlib.run.checkpoint import CheckpointManager

if TYPE_CHECKING:
    from dqnlib.collector import EpisodeRecord
    from dqnlib.training.trainer import Trainer


@dataclass(frozen=True)
class EvalResult:
    """One greedy evaluation: the mean and spread of ``returns`` at env step ``step``.

    Args:
        step: The env step of the evaluation.
        returns: Each episode's undiscounted return.
        seconds: Wall-clock seconds it took.
    """

    step: int
    returns: tuple[float, ...]
    seconds: float

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        return float(np.std(self.returns))


@runtime_checkable
class TrainerCallback(Protocol):
    """What the trainer calls on a callback: the five hooks and the state round trip.

    Any object with these methods works; subclass ``Callback`` to get no-op defaults.
    """

    def on_training_start(self, trainer: Trainer) -> None:
        """Called once before the first env step.

        Args:
            trainer: The trainer.
        """
        ...

    def on_step(self, trainer: Trainer) -> None:
        """Called after every vector-env step.

        Args:
            trainer: The trainer.
        """
        ...

    def on_episode_end(self, trainer: Trainer, episode: EpisodeRecord) -> None:
        """Called once per finished training episode.

        Args:
            trainer: The trainer.
            episode: The finished episode.
        """
        ...

    def on_eval(self, trainer: Trainer, result: EvalResult) -> None:
        """Called after each greedy evaluation.

        Args:
            trainer: The trainer.
            result: The evaluation.
        """
        ...

    def on_training_end(self, trainer: Trainer) -> None:
        """Called once when the loop ends.

        Args:
            trainer: The trainer.
        """
        ...

    def state_dict(self) -> dict[str, Any]:
        """Progress to save in a checkpoint."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        ...


class Callback:
    """The ``TrainerCallback`` protocol with no-op hooks; override the ones you need.

    Hooks get the ``Trainer``, whose ``state`` a callback may change: ``state.stop = True``
    ends training, ``state.learning = False`` stops gradient updates but keeps acting.
    """

    def on_training_start(self, trainer: Trainer) -> None:
        """Called once before the first env step.

        Args:
            trainer: The trainer.
        """

    def on_step(self, trainer: Trainer) -> None:
        """Called after every vector-env step (``trainer.state.step`` is already advanced).

        Args:
            trainer: The trainer.
        """

    def on_episode_end(self, trainer: Trainer, episode: EpisodeRecord) -> None:
        """Called once per finished training episode.

        Args:
            trainer: The trainer.
            episode: The finished episode.
        """

    def on_eval(self, trainer: Trainer, result: EvalResult) -> None:
        """Called after each greedy evaluation.

        Args:
            trainer: The trainer.
            result: The evaluation.
        """

    def on_training_end(self, trainer: Trainer) -> None:
        """Called once when the loop ends (also when stopped early).

        Args:
            trainer: The trainer.
        """

    def state_dict(self) -> dict[str, Any]:
        """Progress to save in a checkpoint."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """


def crossed(previous_step: int, step: int, every: int) -> bool:
    """True when a multiple of ``every`` lies in ``(previous_step, step]``.

    Args:
        previous_step: The step before.
        step: The step now.
        every: The period (<= 0: never).
    """
    return every > 0 and step // every > previous_step // every


class EvalCallback(Callback):
    """Greedy evaluation every ``every_steps`` env steps on a separate environment.

    While learning is frozen (``trainer.state.learning`` False: the policy cannot change),
    each interval is ``frozen_backoff`` times the one before (1.0: every ``every_steps`` all
    along), so a frozen policy is still checked on new episodes without spending most of the
    run on it; the interval returns to ``every_steps`` if learning resumes. Evaluations fall
    on multiples of ``every_steps``. Each evaluation plays new episodes (seed + 10,000 x its
    index).

    Args:
        make_env: Builds the evaluation env (a single, non-vector gymnasium env), once.
        every_steps: Env steps between evaluations (>= 1).
        episodes: Episodes per evaluation (>= 1).
        seed: The first evaluation's seed; evaluation i uses seed + 10,000 i.
        frozen_backoff: The factor the interval grows by while learning is frozen (>= 1; 1: no
            back-off).

    Raises:
        ValueError: If a value is out of range.
    """

    def __init__(
        self,
        make_env: Callable[[], gym.Env],
        every_steps: int,
        episodes: int = 10,
        seed: int = 0,
        frozen_backoff: float = 1.0,
    ) -> None:
        if every_steps < 1:
            raise ValueError(f"every_steps must be >= 1, got {every_steps}")
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        if not frozen_backoff >= 1.0:
            raise ValueError(f"frozen_backoff must be >= 1, got {frozen_backoff}")
        self.env = make_env()
        self.every_steps = every_steps
        self.episodes = episodes
        self.seed = seed
        self.frozen_backoff = frozen_backoff
        self.history: list[EvalResult] = []
        self._last_step = 0
        self._interval = float(every_steps)
        self._next_due: int | None = None  # None: the next multiple of every_steps

    def on_step(self, trainer: Trainer) -> None:
        """Evaluate when an evaluation is due.

        Args:
            trainer: The trainer.
        """
        step = trainer.state.step
        due = (
            crossed(self._last_step, step, self.every_steps)
            if self._next_due is None
            else step >= self._next_due
        )
        self._last_step = step
        if not due:
            return
        self.run(trainer)
        if trainer.state.learning:
            self._interval, self._next_due = float(self.every_steps), None
            return
        self._interval = min(self._interval * self.frozen_backoff, 2.0**53)  # stays finite
        wait = math.ceil(self._interval / self.every_steps) * self.every_steps
        self._next_due = (step // self.every_steps) * self.every_steps + wait

    def run(self, trainer: Trainer) -> EvalResult:
        """Evaluate now, log the result and tell every callback.

        Args:
            trainer: The trainer (its agent's ``predict`` plays).

        Returns:
            The evaluation.
        """
        start = time.perf_counter()
        eval_seed = self.seed + 10_000 * len(self.history)
        returns = evaluate(trainer.agent.predict, self.env, self.episodes, seed=eval_seed)
        result = EvalResult(trainer.state.step, tuple(returns), time.perf_counter() - start)
        self.history.append(result)
        trainer.record_eval(result)
        return result

    def on_training_end(self, trainer: Trainer) -> None:
        """Close the evaluation env.

        Args:
            trainer: The trainer.
        """
        self.env.close()

    def state_dict(self) -> dict[str, Any]:
        """The evaluation history and schedule."""
        return {
            "last_step": self._last_step,
            "history": [[r.step, list(r.returns), r.seconds] for r in self.history],
            "interval": self._interval,
            "next_due": self._next_due,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self._last_step = int(state["last_step"])
        self.history = [EvalResult(int(s), tuple(r), float(t)) for s, r, t in state["history"]]
        self._interval = float(state.get("interval", self.every_steps))  # 0.2.0: no back-off
        next_due = state.get("next_due")
        self._next_due = None if next_due is None else int(next_due)


class EarlyStopping(Callback):
    """The thesis' optimal policy extraction: act once a score is reached K times in a row.

    ``source="train"`` counts training-episode returns, ``"eval"`` greedy evaluation means.
    ``action="stop"`` ends training; ``"freeze"`` stops learning but keeps acting, so the
    frozen policy keeps being evaluated and logged.

    Args:
        threshold: The score to reach.
        times_in_a_row: Consecutive scores >= threshold that trigger it (>= 1).
        source: "train" (non-random training episode returns) or "eval" (evaluation means).
        action: "stop" (end training) or "freeze" (stop learning, keep acting).

    Raises:
        ConfigError: If a value is out of range.
    """

    def __init__(
        self,
        threshold: float,
        times_in_a_row: int = 5,
        source: Literal["train", "eval"] = "train",
        action: Literal["stop", "freeze"] = "stop",
    ) -> None:
        EarlyStopConfig(threshold, times_in_a_row, source, action).validate("early stopping")
        self.threshold = threshold
        self.times_in_a_row = times_in_a_row
        self.source = source
        self.action = action
        self.streak = 0
        self.triggered_at: int | None = None

    def _score(self, trainer: Trainer, score: float) -> None:
        if self.triggered_at is not None:
            return
        self.streak = self.streak + 1 if score >= self.threshold else 0
        if self.streak >= self.times_in_a_row:
            self.triggered_at = trainer.state.step
            if self.action == "stop":
                trainer.state.stop = True
            else:
                trainer.state.learning = False
            trainer.record_event("early_stop", action=self.action, score=score,
                                 threshold=self.threshold)  # fmt: skip

    def summary(self) -> str | None:
        """One line for the end of a run: when the threshold was reached and what followed."""
        if self.triggered_at is None:
            return None
        what = "training stopped" if self.action == "stop" else "learning frozen from there"
        times = "" if self.times_in_a_row == 1 else f" {self.times_in_a_row} times in a row"
        return (
            f"solved at env step {self.triggered_at} ({self.source} score >= {self.threshold:g}"
            f"{times}): {what}"
        )

    def on_episode_end(self, trainer: Trainer, episode: EpisodeRecord) -> None:
        """Count a finished training episode's return (``source="train"``; random episodes skipped).

        Args:
            trainer: The trainer.
            episode: The finished episode.
        """
        if self.source == "train" and not episode.random:
            self._score(trainer, episode.episode_return)

    def on_eval(self, trainer: Trainer, result: EvalResult) -> None:
        """Count an evaluation's mean (``source="eval"``).

        Args:
            trainer: The trainer.
            result: The evaluation.
        """
        if self.source == "eval":
            self._score(trainer, result.mean)

    def state_dict(self) -> dict[str, Any]:
        """The streak and the step it triggered at."""
        return {"streak": self.streak, "triggered_at": self.triggered_at}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.streak = int(state["streak"])
        self.triggered_at = state["triggered_at"]


class CheckpointCallback(Callback):
    """Saves ``trainer.state_dict()`` every ``every_steps`` env steps and at the end.

    With one env a due checkpoint waits for the end of the running episode (at most
    ``every_steps`` more steps), so that resuming reproduces the uninterrupted run exactly.

    Args:
        manager: Where the checkpoints are written (and pruned).
        every_steps: Env steps between checkpoints (>= 1).
        extra: Called with the trainer at each save; its dict is saved under ``"extra"``. None:
            nothing extra.

    Raises:
        ValueError: If ``every_steps`` < 1.
    """

    def __init__(
        self,
        manager: CheckpointManager,
        every_steps: int,
        extra: Callable[[Trainer], dict[str, Any]] | None = None,
    ) -> None:
        if every_steps < 1:
            raise ValueError(f"every_steps must be >= 1, got {every_steps}")
        self.manager = manager
        self.every_steps = every_steps
        self.extra = extra
        self.due_since: int | None = None
        self._last_step = 0
        self.saved_steps: list[int] = []
        self.saved_at_boundary = False
        self.boundary_step: int | None = None

    def on_step(self, trainer: Trainer) -> None:
        """Save when a checkpoint is due (with one env, at the end of the running episode).

        Args:
            trainer: The trainer.
        """
        step = trainer.state.step
        if self.due_since is None and crossed(self._last_step, step, self.every_steps):
            self.due_since = step
        self._last_step = step
        if self.due_since is None:
            return
        at_boundary = trainer.collector.at_episode_boundary
        if at_boundary or step - self.due_since >= self.every_steps:
            self.save(trainer)

    def on_training_end(self, trainer: Trainer) -> None:
        """Save the end of the run, unless one env is caught mid-episode after a checkpoint at
        an episode boundary: that one is kept as the newest, so a ``--resume`` that extends
        the run replays the steps since it and continues exactly as an uninterrupted run of
        the new total would (a mid-episode checkpoint would cut the running episode). A run
        stopped by a callback (e.g. divergence) always saves its end.

        Args:
            trainer: The trainer.
        """
        if self.saved_steps and self.saved_steps[-1] == trainer.state.step:
            return
        collector = trainer.collector
        if (
            collector.num_envs == 1
            and self.saved_at_boundary
            and not collector.at_episode_boundary
            and trainer.state.stop_reason is None
        ):
            return
        self.save(trainer)

    def save(self, trainer: Trainer) -> None:
        """Write a checkpoint now (the callback's own state included).

        Args:
            trainer: The trainer whose ``state_dict()`` is saved.
        """
        self.due_since = None
        step = trainer.state.step
        self.saved_steps.append(step)
        self.saved_at_boundary = trainer.collector.at_episode_boundary
        if self.saved_at_boundary and trainer.collector.num_envs == 1:
            self.boundary_step = step  # the checkpoint an exact resume starts from
        if trainer.logger is not None:  # the rows the checkpoint counts are on the disk first
            trainer.logger.fsync()
        state = trainer.state_dict()
        if self.extra is not None:
            state["extra"] = self.extra(trainer)
        # Pruning never takes the newest boundary checkpoint (one env: resume starts there).
        self.manager.protected = set() if self.boundary_step is None else {self.boundary_step}
        self.manager.save(state, step, boundary=self.saved_at_boundary)

    def state_dict(self) -> dict[str, Any]:
        """The saved steps and the newest boundary checkpoint."""
        return {
            "last_step": self._last_step,
            "saved_steps": list(self.saved_steps),
            "saved_at_boundary": self.saved_at_boundary,
            "boundary_step": self.boundary_step,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self._last_step = int(state["last_step"])
        self.saved_steps = [int(s) for s in state["saved_steps"]]
        self.saved_at_boundary = bool(state["saved_at_boundary"])
        self.boundary_step = state["boundary_step"]
        self.manager.protected = set() if self.boundary_step is None else {self.boundary_step}
        self.due_since = None
