"""Acting cost: ``DQNAgent.act`` and ``predict`` calls/s on the CartPole dueling network
(4-256-256, dueling head; the ``dueling-ddqn`` preset), with the numpy acting path
(``numpy_acting=True``, the default) against torch (``numpy_acting=False``).

``act`` runs epsilon-greedy at epsilon 0.05 (the CartPole presets' floor), so most steps
compute the network; ``predict`` is the greedy call evaluation makes. Observations are
random CartPole-sized float32 rows; the CPU settings are the config's, as ``build_trainer``
applies them (one torch thread, one BLAS thread for numpy). 1e6 / rate is the cost in us per
call.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.budgets import Budget
from benchmarks.harness import Comparison, Contender, Measurement, Trial, require
from benchmarks.harness import timed_rate as _rate


def _agent(num_envs: int, numpy_acting: bool) -> Any:
    import gymnasium as gym

    from dqnlib.builders import apply_cpu_settings, build_agent
    from dqnlib.presets import resolve_config

    overrides = ["exploration.eps_start=0.05", "exploration.eps_end=0.05"]
    config = resolve_config("CartPole-v1", "dueling-ddqn", seed=0, overrides=overrides)
    apply_cpu_settings(config)  # as build_trainer: 1 torch thread, 1 BLAS thread, no denormals
    space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
    agent = build_agent(config, space, gym.spaces.Discrete(2), num_envs)
    agent.numpy_acting = numpy_acting
    return agent


def acting(num_envs: int, numpy_acting: bool, calls: int, greedy: bool) -> Any:
    """A trial: ``calls`` calls of ``act`` (or ``predict`` when ``greedy``); calls/s."""

    def setup() -> Trial:
        require("dqnlib.networks.numpy_forward")
        agent = _agent(num_envs, numpy_acting)
        obs = np.random.default_rng(0).standard_normal((num_envs, 4)).astype(np.float32)
        call = (lambda step: agent.predict(obs)) if greedy else (lambda step: agent.act(obs, step))

        def trial(_: int) -> Measurement:
            def body() -> None:
                for step in range(calls):
                    call(step)

            return Measurement({"calls_per_s": _rate(calls, body)})

        return trial

    return setup


def comparisons(budget: Budget) -> list[Comparison]:
    """numpy against torch acting, at 1, 8 and 64 envs (64: ``NUMPY_MAX_BATCH``)."""
    calls = budget.acting_calls
    out = []
    for n in (1, 8, 64):
        out.append(
            Comparison(
                f"acting_x{n}",
                f"Calls/s of DQNAgent.act (epsilon 0.05) and predict, CartPole dueling network "
                f"4-256-256, batch {n}: the numpy acting path against torch. us per call = "
                "1e6 / rate.",
                {"calls_per_s": "calls/s"},
                [
                    Contender("numpy-act", acting(n, True, calls, greedy=False)),
                    Contender("torch-act", acting(n, False, calls, greedy=False)),
                    Contender("numpy-predict", acting(n, True, calls, greedy=True)),
                    Contender("torch-predict", acting(n, False, calls, greedy=True)),
                ],
                reference="numpy-act",
            )
        )
    return out
