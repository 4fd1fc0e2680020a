"""Distributed throughput: env steps/s and updates/s of ``dqnlib train`` on CartPole-v1 with
the single-process trainer against the Ray backend with 1, 2 and 4 actors (and the
synchronous backend with 2, the same parts in one process), each trial a whole ``dqnlib
train`` process, timed by the trainer's own clock (Ray's start, paid once per run, is
reported apart as ``start_s``).

Two comparisons: ``distributed_learning`` (the ddqn preset, one update per env step: the
learner bounds it) and ``distributed_collect`` (no update at all: ``learning_starts`` past
the budget, so the figure is acting, shipping blocks and storing them: where actors scale).
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.budgets import Budget
from benchmarks.harness import Comparison, Contender, Measurement, Trial, require

DONE = re.compile(r"done: (\d+) steps, (\d+) episodes, (\d+) updates in ([\d.]+) s")


def train(steps: int, learning: bool, actors: int, backend: str) -> Trial:
    """A trial: one ``dqnlib train`` process of ``steps`` env steps; its rates."""
    args = [
        "CartPole-v1",
        "--preset",
        "ddqn",
        "--seed",
        "0",
        "--steps",
        str(steps),
        "--no-progress",
        "--set",
        "eval.every_steps=0",
        "--set",
        "checkpoint.every_steps=0",
        "--set",
        "early_stop.threshold=null",
        "--set",
        "torch_threads=1",
    ]
    if not learning:
        args += ["--set", f"train.learning_starts={steps * 10}"]
    if actors:
        args += [
            "--set",
            f"distributed.actors={actors}",
            "--set",
            f'distributed.backend="{backend}"',
            "--set",
            "distributed.throughput_every_s=0",
        ]

    def trial(_: int) -> Measurement:
        with tempfile.TemporaryDirectory(prefix="dqb-") as tmp:
            started = time.perf_counter()
            done = subprocess.run(
                [sys.executable, "-m", "dqnlib", "train", *args, "--run-dir", str(Path(tmp) / "r")],
                capture_output=True,
                text=True,
            )
            wall = time.perf_counter() - started
        found = DONE.search(done.stdout)
        if done.returncode != 0 or found is None:
            raise RuntimeError(f"dqnlib train failed ({done.returncode}): {done.stderr[-400:]}")
        env_steps, _, updates, seconds = (float(v) for v in found.groups())
        return Measurement(
            {
                "env_steps_per_s": env_steps / seconds,
                "updates_per_s": updates / seconds,
                "start_s": wall - seconds,
            }
        )

    return trial


def contender(
    name: str, steps: int, learning: bool, actors: int = 0, backend: str = "sync"
) -> Contender:
    """The run ``name``: one process (``actors`` 0) or ``actors`` actors on ``backend``."""

    def setup() -> Trial:
        if backend == "ray":
            require("ray")
        return train(steps, learning, actors, backend)

    return Contender(name, setup)


def comparisons(budget: Budget) -> list[Comparison]:
    """Learning and collecting, one process against ``budget.distributed_actors`` on Ray."""
    if not budget.distributed_actors:
        return []
    steps = budget.distributed_steps
    units = {"env_steps_per_s": "env steps/s", "updates_per_s": "updates/s", "start_s": "s"}
    out = []
    for learning, name, what in (
        (True, "distributed_learning", "learning (1 update per env step)"),
        (False, "distributed_collect", "collecting only"),
    ):
        contenders = [
            contender("single", steps, learning),
            contender("sync-2", steps, learning, 2, "sync"),
            *(contender(f"ray-{n}", steps, learning, n, "ray") for n in budget.distributed_actors),
        ]
        out.append(
            Comparison(
                name,
                f"dqnlib train CartPole-v1 (ddqn, {steps} env steps, {what}): one process "
                f"against the synchronous backend with 2 actors and Ray with "
                f"{', '.join(map(str, budget.distributed_actors))} actors and 1 shard; rates by "
                f"the trainer's clock, start_s the rest of the process's wall time.",
                units,
                contenders,
                reference="single",
            )
        )
    return out
