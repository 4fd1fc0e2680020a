"""The CartPole-v1 time-to-solve protocol shared by every contender.

A greedy evaluation of `episodes` episodes runs every `every` env steps on its own environment
(the same reset seeds for every contender); its time is excluded from the training clock. A run
"solves" at the first evaluation whose mean return reaches the threshold; stability is the
share of the LATER evaluations that stay at or above it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

ENV_ID = "CartPole-v1"
EVAL_SEED = 1_000_000


class TrainClock:
    """Wall-clock seconds of training, with evaluation intervals cut out."""

    def __init__(self) -> None:
        self._start = time.perf_counter()
        self._excluded = 0.0

    def seconds(self) -> float:
        """Training seconds so far (evaluation excluded)."""
        return time.perf_counter() - self._start - self._excluded

    def exclude(self, seconds: float) -> None:
        """Remove `seconds` (an evaluation) from the training time."""
        self._excluded += seconds


def greedy_return(
    act: Callable[[np.ndarray], np.ndarray], episodes: int, seed: int = EVAL_SEED
) -> float:
    """Mean return of `episodes` CartPole-v1 episodes; `act` maps obs [1, 4] to actions [1]."""
    from benchmarks.score_protocol import greedy_mean

    return greedy_mean(act, ENV_ID, episodes, seed)


@dataclass
class EvalRecorder:
    """Runs the evaluation when `step` crosses a multiple of `every`, and keeps the curve."""

    act: Callable[[np.ndarray], np.ndarray]
    every: int
    episodes: int
    train_seconds: Callable[[], float] | None = None
    """The library's own training clock if it keeps one with evaluation excluded; else ours."""
    clock: TrainClock = field(default_factory=TrainClock)
    curve: list[dict[str, float]] = field(default_factory=list)
    _next: int = 0

    def __post_init__(self) -> None:
        if self.every < 1:
            raise ValueError(f"every must be >= 1, got {self.every}")
        self._next = self.every

    def maybe_evaluate(self, step: int) -> None:
        """Evaluate once if `step` reached the next multiple of `every` (untimed)."""
        if step < self._next:
            return
        self.evaluate(step)
        while self._next <= step:
            self._next += self.every

    def evaluate(self, step: int) -> None:
        """Evaluate now and record (step, return, training seconds)."""
        start = time.perf_counter()
        mean = greedy_return(self.act, self.episodes)
        self.clock.exclude(time.perf_counter() - start)
        seconds = self.train_seconds() if self.train_seconds else self.clock.seconds()
        self.curve.append({"env_step": float(step), "eval_return": mean, "train_s": seconds})

    def finish(self, step: int) -> None:
        """A last evaluation at the end of the budget, unless one was just taken there."""
        if not self.curve or self.curve[-1]["env_step"] < step:
            self.evaluate(step)


def solve_metrics(curve: list[dict[str, float]], threshold: float) -> dict[str, float]:
    """steps_to_solve and seconds_to_solve (inf if never solved, so medians stay honest),
    stability (share of the evaluations after the first solve that stay >= threshold; nan if
    none), train_s_total and final_return."""
    nan, never = float("nan"), float("inf")
    first = next((i for i, p in enumerate(curve) if p["eval_return"] >= threshold), None)
    later = curve[first + 1 :] if first is not None else []
    return {
        "steps_to_solve": curve[first]["env_step"] if first is not None else never,
        "seconds_to_solve": curve[first]["train_s"] if first is not None else never,
        "stability": (
            sum(p["eval_return"] >= threshold for p in later) / len(later) if later else nan
        ),
        "train_s_total": curve[-1]["train_s"] if curve else nan,
        "final_return": curve[-1]["eval_return"] if curve else nan,
    }


UNITS = {
    "steps_to_solve": "env steps",
    "seconds_to_solve": "s (training, eval excluded)",
    "stability": "share of later evals >= threshold",
    "train_s_total": "s for the whole budget",
    "final_return": "return",
}
