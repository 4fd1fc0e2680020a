"""The peers' own tuned settings for the time-to-score comparison, cited per source.

SB3 DQN: rl-baselines3-zoo ``hyperparams/dqn.yml`` at commit ce95481b; sb3-contrib QR-DQN:
the zoo's ``hyperparams/qrdqn.yml`` at commit da0ae557 (the zoo tunes LunarLander-v2; v3 is
the same task with v2's bugs fixed, and is what gymnasium 1.x registers). Tianshou DQN: its
own examples, ``examples/discrete/discrete_dqn.py`` (CartPole, commit 03132cc0, as
`benchmarks.solve_peers`), ``examples/box2d/acrobot_dualdqn.py`` (commit fa39b7c7) and
``examples/box2d/lunarlander_dqn.py`` (commit f3e61ae9); Tianshou has no MountainCar DQN
example, so it is not run there (its row says so). Budgets are the sources' own: a tuned
schedule (epsilon over a fraction of the budget) depends on them.
"""

from __future__ import annotations

from typing import Any

from benchmarks.solve_peers import SB3_ZOO_CARTPOLE, TIANSHOU_CARTPOLE

_ZOO_ACROBOT_LUNAR = {
    "learning_rate": 6.3e-4,
    "batch_size": 128,
    "buffer_size": 50_000,
    "learning_starts": 0,
    "gamma": 0.99,
    "target_update_interval": 250,
    "train_freq": 4,
    "gradient_steps": -1,
    "exploration_fraction": 0.12,
    "exploration_final_eps": 0.1,
}
_ZOO_MOUNTAINCAR = {
    "learning_rate": 4e-3,
    "batch_size": 128,
    "buffer_size": 10_000,
    "learning_starts": 1_000,
    "gamma": 0.98,
    "target_update_interval": 600,
    "train_freq": 16,
    "gradient_steps": 8,
    "exploration_fraction": 0.2,
    "exploration_final_eps": 0.07,
}

ZOO_DQN: dict[str, tuple[int, dict[str, Any]]] = {
    "CartPole-v1": (50_000, SB3_ZOO_CARTPOLE),
    "Acrobot-v1": (100_000, _ZOO_ACROBOT_LUNAR | {"policy_kwargs": {"net_arch": [256, 256]}}),
    "LunarLander-v3": (100_000, _ZOO_ACROBOT_LUNAR | {"policy_kwargs": {"net_arch": [256, 256]}}),
    "MountainCar-v0": (120_000, _ZOO_MOUNTAINCAR | {"policy_kwargs": {"net_arch": [256, 256]}}),
}
"""env -> (n_timesteps, DQN keyword arguments)."""

ZOO_QRDQN: dict[str, tuple[int, dict[str, Any]]] = {
    "CartPole-v1": (
        50_000,
        SB3_ZOO_CARTPOLE | {"policy_kwargs": {"net_arch": [256, 256], "n_quantiles": 10}},
    ),
    "Acrobot-v1": (
        100_000,
        _ZOO_ACROBOT_LUNAR | {"policy_kwargs": {"net_arch": [256, 256], "n_quantiles": 25}},
    ),
    "LunarLander-v3": (
        100_000,
        {
            "learning_rate": ("linear", 1.5e-3),
            "batch_size": 128,
            "buffer_size": 100_000,
            "learning_starts": 10_000,
            "gamma": 0.995,
            "target_update_interval": 1,
            "train_freq": 256,
            "gradient_steps": -1,
            "exploration_fraction": 0.24,
            "exploration_final_eps": 0.18,
            "policy_kwargs": {"net_arch": [256, 256], "n_quantiles": 170},
        },
    ),
    "MountainCar-v0": (
        120_000,
        _ZOO_MOUNTAINCAR | {"policy_kwargs": {"net_arch": [256, 256], "n_quantiles": 25}},
    ),
}
"""env -> (n_timesteps, QRDQN keyword arguments); ``("linear", x)``: the zoo's ``lin_x``, a
learning rate falling linearly from x to 0 over the budget."""

TIANSHOU_DQN: dict[str, dict[str, Any]] = {
    "CartPole-v1": TIANSHOU_CARTPOLE
    | {
        "updates_per_env_step": 1 / TIANSHOU_CARTPOLE["collect_env_steps"],
        "dueling": None,
        "eps": ("constant", TIANSHOU_CARTPOLE["eps_train"]),
        "steps": 10 * 10_000,
    },
    "Acrobot-v1": {
        "lr": 1e-3,
        "batch_size": 64,
        "num_train_envs": 10,
        "gamma": 0.95,
        "n_step": 3,
        "target_update_freq": 320,
        "buffer_size": 20_000,
        "collect_env_steps": 100,
        "updates_per_env_step": 0.01,
        "hidden_sizes": [128],
        "dueling": ([128, 128], [128, 128]),
        "eps": ("acrobot", 0.5),
        "steps": 10 * 100_000,
    },
    "LunarLander-v3": {
        "lr": 0.013,
        "batch_size": 128,
        "num_train_envs": 16,
        "gamma": 0.99,
        "n_step": 4,
        "target_update_freq": 500,
        "buffer_size": 100_000,
        "collect_env_steps": 16,
        "updates_per_env_step": 0.0625,
        "hidden_sizes": [128, 128],
        "dueling": ([128, 128], [128, 128]),
        "eps": ("exponential", 0.73, 0.01),
        "steps": 10 * 80_000,
    },
}
"""env -> the example's settings: ``eps`` is its training epsilon schedule, ``dueling`` its
(Q, V) hidden sizes or None, ``steps`` its epochs x steps per epoch."""


def tianshou_epsilon(schedule: tuple[Any, ...], env_step: int) -> float:
    """The training epsilon of a Tianshou example's ``train_fn`` at ``env_step``."""
    kind = schedule[0]
    if kind == "constant":
        return float(schedule[1])
    if kind == "exponential":  # lunarlander_dqn.py: eps_train * (1 - 5e-6) ** step, floored
        return max(schedule[1] * (1 - 5e-6) ** env_step, schedule[2])
    if kind == "acrobot":  # acrobot_dualdqn.py: flat to 100k, halved linearly by 500k
        eps = schedule[1]
        if env_step <= 100_000:
            return eps
        if env_step <= 500_000:
            return eps - (env_step - 100_000) / 400_000 * (0.5 * eps)
        return 0.5 * eps
    raise ValueError(f"unknown Tianshou epsilon schedule {kind!r}")
