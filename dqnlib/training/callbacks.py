"""Callbacks of the training loop: greedy evaluation and early stopping (the thesis' optimal
policy extraction); the hooks they implement are in ``dqnlib.training.hooks``, checkpoints in
``dqnlib.training.checkpoints``."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

import gymnasium as gym

from dqnlib.config.running import EarlyStopConfig
from dqnlib.evaluation import evaluate

if TYPE_CHECKING:
    from dqnlib.episodes import EpisodeRecord
    from dqnlib.training.trainer import Trainer


from dqnlib.training.checkpoints import CheckpointCallback
from dqnlib.training.hooks import Callback, EvalResult, TrainerCallback, crossed

__all__ = [
    "Callback",
    "CheckpointCallback",
    "EarlyStopping",
    "EvalCallback",
    "EvalResult",
    "TrainerCallback",
    "crossed",
]


class EvalCallback(Callback):
    """Greedy evaluation every ``every_steps`` env steps on a separate environment.

    While learning is frozen (``trainer.state.learning`` False: the policy cannot change),
    each interval is ``frozen_backoff`` times the one before (1.0: every ``every_steps`` all
    along), so a frozen policy is still checked on new episodes without spending most of the
    run on it; the interval returns to ``every_steps`` if learning resumes. Evaluations fall
    on multiples of ``every_steps``, and one more at the end of training when the last was
    not there. Each evaluation plays new episodes (seed + 10,000 x its index).

    Args:
        make_env: Builds the evaluation env (a single, non-vector gymnasium env), once.
        every_steps: Env steps between evaluations (>= 1).
        episodes: Episodes per evaluation (>= 1).
        seed: The first evaluation's seed; evaluation i uses seed + 10,000 i.
        frozen_backoff: The factor the interval grows by while learning is frozen (>= 1; 1: no
            back-off).
        on_best: Called with the trainer and the evaluation whenever an evaluation's mean is
            finite and above every earlier one's (not after a divergence stop); None: nothing.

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
        on_best: Callable[[Trainer, EvalResult], None] | None = None,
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
        self.on_best = on_best
        self.best: EvalResult | None = None
        """The evaluation with the highest finite mean so far (the first of equals)."""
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
        reset = getattr(trainer.agent, "reset_predict", None)  # a recurrent agent's state
        returns = evaluate(trainer.agent.predict, self.env, self.episodes, eval_seed, reset)
        result = EvalResult(trainer.state.step, tuple(returns), time.perf_counter() - start)
        self.history.append(result)
        diverged = (trainer.state.stop_reason or "").startswith("divergence")
        better = self.best is None or result.mean > self.best.mean
        if math.isfinite(result.mean) and not diverged and better:
            self.best = result
            if self.on_best is not None:
                self.on_best(trainer, result)
        trainer.record_eval(result)
        return result

    def on_training_end(self, trainer: Trainer) -> None:
        """Evaluate the final policy (unless the last evaluation was at this step), then close
        the evaluation env: every run ends with an evaluation of what it hands over.

        Args:
            trainer: The trainer.
        """
        last = self.history[-1].step if self.history else 0
        if trainer.state.step > last:
            self.run(trainer)
        self.env.close()

    def state_dict(self) -> dict[str, Any]:
        """The evaluation history and schedule."""
        return {
            "last_step": self._last_step,
            "history": [[r.step, list(r.returns), r.seconds] for r in self.history],
            "interval": self._interval,
            "next_due": self._next_due,
            "best": None if self.best is None else self.history.index(self.best),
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
        best = state.get("best")  # 0.2.0 kept no best
        self.best = None if best is None else self.history[int(best)]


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
            trainer.record_event(
                "early_stop", action=self.action, score=score, threshold=self.threshold
            )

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
