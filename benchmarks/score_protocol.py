"""The time-to-score protocol every library is held to (the wall-clock issue's harness).

A run is one process: the library imported, its agent built and trained with its own loop.
Every ``every`` env steps (the same interval for every library on an env) the run plays
``EPISODES`` greedy episodes on an env of its own with fixed reset seeds; when their mean
reaches the env's threshold it plays ``CONFIRM`` more (other fixed seeds), and a mean at the
threshold there is a hit: the run prints it and ends. Evaluation time is part of the clock
(a user waits for it too); the driver (`benchmarks.time_to_score`) times each run from its
spawn, start-up included, and censors it at its limit.

Each evaluation is one JSON line on stdout: ``{"event": "eval", "step": .., "mean": ..,
"confirm": ..|null}``; a hit adds ``"hit": true``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Task:
    """An env of the comparison: its threshold and the evaluation interval in env steps."""

    env_id: str
    threshold: float
    every: int


TASKS: dict[str, Task] = {
    task.env_id: task
    for task in (
        Task("CartPole-v1", 475.0, 1_000),
        Task("Acrobot-v1", -100.0, 2_000),
        Task("LunarLander-v3", 200.0, 5_000),
        Task("MountainCar-v0", -110.0, 2_000),
    )
}
EPISODES, CONFIRM = 10, 100
EVAL_SEED, CONFIRM_SEED = 1_000_000, 2_000_000


def greedy_mean(
    act: Callable[[np.ndarray], np.ndarray], env_id: str, episodes: int, seed: int
) -> float:
    """Mean return of ``episodes`` episodes of ``env_id`` (reset seeds ``seed``, ``seed + 1``,
    ...); ``act`` maps an observation batch ``[1, ...]`` to actions ``[1]``."""
    import gymnasium as gym

    env = gym.make(env_id)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action = int(np.asarray(act(np.asarray(obs)[None])).reshape(-1)[0])
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return float(np.mean(returns))


class ScoreWatch:
    """Evaluates when the env step crosses the next multiple of the task's interval, prints
    each evaluation as a JSON line, and says when a hit is confirmed."""

    def __init__(self, task: Task, act: Callable[[np.ndarray], np.ndarray]) -> None:
        self.task, self.act = task, act
        self.next_step = task.every
        self.hit = False

    def maybe_evaluate(self, step: int) -> bool:
        """Evaluate if ``step`` reached the next interval; True once a hit is confirmed."""
        if self.hit or step < self.next_step:
            return self.hit
        while self.next_step <= step:
            self.next_step += self.task.every
        mean = greedy_mean(self.act, self.task.env_id, EPISODES, EVAL_SEED)
        confirm = None
        if mean >= self.task.threshold:
            confirm = greedy_mean(self.act, self.task.env_id, CONFIRM, CONFIRM_SEED)
            self.hit = confirm >= self.task.threshold
        line = {"event": "eval", "step": int(step), "mean": mean, "confirm": confirm}
        print(json.dumps(line | ({"hit": True} if self.hit else {})), flush=True)
        return self.hit


def report_end(step: int) -> None:
    """The run's budget ended without a hit (its last line)."""
    print(json.dumps({"event": "end", "step": int(step)}), flush=True)
    sys.stdout.flush()
