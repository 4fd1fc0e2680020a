"""QR-DQN update throughput: gradient steps/s of dqnlib's quantile rule against SB3-contrib's
``QRDQN.train()``, with the RL zoo's Acrobot QR-DQN sizes (25 quantiles, batch 128) on the
4-256-256 MLP of the other update benchmarks.

Contenders: ``dqnlib-qr`` (``QuantileRule(double=False)``: the next action by the target
network's mean, as SB3-contrib's), ``dqnlib-qr-double`` (the presets' Double selection: one
more online forward) and ``sb3-contrib-qr`` (its default Adam, the zoo's Acrobot lr). Both
libraries sample from their own replay of the same random transitions; kappa 1 and gradient
clipping at 10 everywhere.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from benchmarks.budgets import Budget
from benchmarks.harness import Comparison, Contender, Measurement, Trial, require
from benchmarks.harness import timed_rate as _rate
from benchmarks.replay_data import OBS_DIM, make_transitions
from benchmarks.update_throughput import FILL, HIDDEN, MAX_GRAD_NORM, fill_sb3

QUANTILES = 25  # rl-baselines3-zoo hyperparams/qrdqn.yml, Acrobot-v1
BATCH = 128
LEARNING_RATE = 6.3e-4


def dqnlib_qr(updates: int, double: bool) -> Callable[[], Trial]:
    """dqnlib ``DQNAgent.update()`` with a quantile head and ``QuantileRule``."""

    def setup() -> Trial:
        require("dqnlib.agents")
        import gymnasium as gym
        import torch

        from benchmarks.replay_ours import fill_bulk, make_buffer
        from dqnlib.agents import DQNAgent
        from dqnlib.networks import build_q_network
        from dqnlib.rules import QuantileRule
        from dqnlib.target_update import HardUpdate

        torch.manual_seed(0)
        space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        network = build_q_network(space, 2, hidden_sizes=HIDDEN, head="quantile",
                                  head_args={"quantiles": QUANTILES})  # fmt: skip
        replay = make_buffer(100_000)
        fill_bulk(replay, make_transitions(FILL))
        agent = DQNAgent(
            network, 2, replay,
            optimizer=torch.optim.Adam(network.parameters(), lr=LEARNING_RATE, fused=True),
            update_rule=QuantileRule(kappa=1.0, double=double), target_updater=HardUpdate(250),
            batch_size=BATCH, grad_clip_norm=MAX_GRAD_NORM,
        )  # fmt: skip

        def trial(_: int) -> Measurement:
            def body() -> None:
                for step in range(updates):
                    agent.update(step)

            torch.set_flush_denormal(True)  # as build_trainer sets it
            try:
                return Measurement({"updates_per_s": _rate(updates, body)})
            finally:
                torch.set_flush_denormal(False)

        return trial

    return setup


def sb3_contrib_qr(updates: int) -> Callable[[], Trial]:
    """SB3-contrib ``QRDQN.train(gradient_steps=updates, batch_size=128)``."""

    def setup() -> Trial:
        require("sb3_contrib")
        import gymnasium as gym
        from sb3_contrib import QRDQN

        model = QRDQN(
            "MlpPolicy", gym.make("CartPole-v1"), learning_rate=LEARNING_RATE,
            batch_size=BATCH, buffer_size=100_000, learning_starts=0,
            target_update_interval=250, max_grad_norm=MAX_GRAD_NORM,
            policy_kwargs={"net_arch": list(HIDDEN), "n_quantiles": QUANTILES},
            seed=0, device="cpu",
        )  # fmt: skip
        fill_sb3(model)

        def trial(_: int) -> Measurement:
            rate = _rate(updates, lambda: model.train(updates, BATCH))
            return Measurement({"updates_per_s": rate})

        return trial

    return setup


def comparisons(budget: Budget) -> list[Comparison]:
    """The QR-DQN update comparison at the size of ``budget``."""
    n = budget.updates
    return [
        Comparison(
            "qr_update",
            "Gradient steps/s of QR-DQN, 4-256-256 MLP with 2 x 25 quantile outputs, batch 128, "
            "kappa 1, CPU; each library samples from its own replay. `dqnlib-qr` picks the next "
            "action by the target network's mean, as SB3-contrib does; `dqnlib-qr-double` by "
            "the online network's (the presets' Double selection, one more forward).",
            {"updates_per_s": "gradient steps/s"},
            [
                Contender("dqnlib-qr", dqnlib_qr(n, double=False)),
                Contender("dqnlib-qr-double", dqnlib_qr(n, double=True)),
                Contender("sb3-contrib-qr", sb3_contrib_qr(n)),
            ],
            reference="dqnlib-qr",
        )
    ]
