"""Recurrent costs, paired with the feed-forward path at the same width.

``acting_recurrent_wW``: ``DQNAgent.act`` calls/s at batch 1 (epsilon 0.05, CartPole-sized
observations) of a feed-forward DQN of two hidden layers of W (``dqn``) against an ``r2d2``
network of the same torso with an LSTM or GRU core between it and the head, each on the
numpy acting path, and the LSTM on torch for scale. The issue's goal is a recurrent act at
most 1.5x the feed-forward one: a paired ratio of at least 0.67.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.budgets import Budget
from benchmarks.harness import Comparison, Contender, Measurement, Trial, require
from benchmarks.harness import timed_rate as _rate

EXPLORE = ["exploration.eps_start=0.05", "exploration.eps_end=0.05"]


def _agent(preset: str, overrides: list[str], numpy_acting: bool = True) -> Any:
    import gymnasium as gym

    from dqnlib.builders import apply_cpu_settings, build_agent
    from dqnlib.presets import resolve_config

    config = resolve_config("CartPole-v1", preset, seed=0, overrides=[*EXPLORE, *overrides])
    apply_cpu_settings(config)  # as build_trainer: 1 torch thread, 1 BLAS thread, no denormals
    space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
    agent = build_agent(config, space, gym.spaces.Discrete(2), 1)
    agent.numpy_acting = numpy_acting
    return agent


def _network(width: int, core: str | None, size: int) -> tuple[str, list[str]]:
    torso = [f"network.hidden_sizes=[{width},{width}]"]
    if core is None:
        return "dqn", torso
    return "r2d2", [*torso, f"network.recurrent_size={size}", f"network.recurrent={core}"]


def acting(width: int, core: str | None, size: int, calls: int, numpy_acting: bool = True) -> Any:
    """A trial: ``calls`` calls of ``act`` at batch 1; calls/s."""

    def setup() -> Trial:
        require("dqnlib.networks.numpy_recurrent")
        agent = _agent(*_network(width, core, size), numpy_acting)
        obs = np.random.default_rng(0).standard_normal((1, 4)).astype(np.float32)
        for step in range(100):  # the numpy evaluator is built at the first call
            agent.act(obs, step)

        def trial(_: int) -> Measurement:
            def body() -> None:
                for step in range(calls):
                    agent.act(obs, step)

            return Measurement({"calls_per_s": _rate(calls, body)})

        return trial

    return setup


def comparisons(budget: Budget) -> list[Comparison]:
    """Recurrent against feed-forward acting: the presets' CartPole networks (torso 4-256-256,
    core 128) and a narrow one (torso 4-64-64, core 64), where the core weighs most; the
    smoke suite (``sequence_fill`` 0) runs the narrow one only and no sequence learning."""
    calls = budget.acting_calls
    out = []
    for width, size in ((256, 128), (64, 64)) if budget.sequence_fill else ((64, 64),):
        out.append(
            Comparison(
                f"acting_recurrent_w{width}",
                f"Calls/s of DQNAgent.act at batch 1 (epsilon 0.05): the feed-forward torso "
                f"4-{width}-{width} and its Q head against the same torso, an LSTM/GRU core of "
                f"{size} and the head, numpy acting path (torch-lstm: the LSTM on torch). "
                "Cost ratio = 1 / paired ratio.",
                {"calls_per_s": "calls/s"},
                [
                    Contender("ff", acting(width, None, size, calls)),
                    Contender("lstm", acting(width, "lstm", size, calls)),
                    Contender("gru", acting(width, "gru", size, calls)),
                    Contender("torch-lstm", acting(width, "lstm", size, calls, numpy_acting=False)),
                ],
                reference="ff",
            )
        )
    return [*out, sequence_comparison(budget)] if budget.sequence_fill else out


def _filled_agent(preset: str, overrides: list[str], fill: int) -> Any:
    """An agent whose replay holds ``fill`` steps of CartPole without velocities, collected
    by its own trainer (random actions: learning never starts)."""
    from dqnlib.launch import build_trainer
    from dqnlib.presets import resolve_config

    settings = [
        f"train.total_steps={fill}",
        f"train.learning_starts={fill + 1}",
        "exploration.eps_start=1.0",
        "exploration.eps_end=1.0",
        "torch_threads=1",
        *overrides,
    ]
    config = resolve_config(SEQUENCE_ENV, preset, seed=0, overrides=settings)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    trainer.close()
    return trainer.agent


def learning(preset: str, overrides: list[str], updates: int, fill: int) -> Any:
    """A trial: ``updates`` calls of ``agent.update()`` (sample, learn, priorities back);
    updates/s."""

    def setup() -> Trial:
        require("dqnlib.replay.sequence_replay")
        agent = _filled_agent(preset, overrides, fill)
        for step in range(3):  # first-call costs (allocation, the optimizer's state)
            agent.update(step)

        def trial(_: int) -> Measurement:
            def body() -> None:
                for step in range(updates):
                    agent.update(step)

            return Measurement({"updates_per_s": _rate(updates, body)})

        return trial

    return setup


SEQUENCE_ENV = "dqnlib/CartPoleNoVelocity-v1"
TRAINED = 320
"""Trained transitions per batch: 4 sequences of 80 steps, or 320 flat transitions."""


def sequence_comparison(budget: Budget) -> Comparison:
    """Sequence replay + recurrent learning against flat replay + feed-forward learning at
    320 trained transitions per batch."""
    updates = max(2, budget.updates // 10)
    fill = budget.sequence_fill
    uniform = ["replay.sampler.name=uniform", "replay.sampler.args={}"]
    prioritized = ["replay.sampler.name=prioritized", 'replay.sampler.args={"alpha": 0.9}']
    flat = [f"train.batch_size={TRAINED}", "agent.rule.args.target=double"]
    sequences = ["train.batch_size=4", "sequence.length=80", "sequence.overlap=40"]
    return Comparison(
        "sequence_learn",
        f"agent.update() calls/s (sample, learn, priorities back) at {TRAINED} trained "
        f"transitions per batch, replay filled with {fill} random steps of {SEQUENCE_ENV}, "
        "torso 3-256-256: flat replay + feed-forward DQN (dqn, batch 320) against sequence "
        "replay + LSTM 128 (r2d2: 4 sequences of 80 trained steps, each with 40 of burn-in, "
        "or none). Transitions/s = 320 x updates/s.",
        {"updates_per_s": "updates/s"},
        [
            Contender("flat-dqn", learning("dqn", flat, updates, fill)),
            Contender(
                "flat-dqn-prioritized", learning("dqn", [*flat, *prioritized], updates, fill)
            ),
            Contender(
                "r2d2-burn40", learning("r2d2", [*sequences, "sequence.burn_in=40"], updates, fill)
            ),
            Contender(
                "r2d2-burn0", learning("r2d2", [*sequences, "sequence.burn_in=0"], updates, fill)
            ),
            Contender(
                "r2d2-burn0-uniform",
                learning("r2d2", [*sequences, "sequence.burn_in=0", *uniform], updates, fill),
            ),
        ],
        reference="flat-dqn",
    )
