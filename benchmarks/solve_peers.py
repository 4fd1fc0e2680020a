"""CartPole-v1 time to solve for the peers, each driven by its own training loop and callbacks.

SB3: the rl-baselines3-zoo CartPole-v1 hyperparameters (DLR-RM/rl-baselines3-zoo,
hyperparams/dqn.yml at commit ce95481b). Tianshou: the hyperparameters of its own CartPole
example (thu-ml/tianshou, examples/discrete/discrete_dqn.py at commit 03132cc0). Both are
evaluated by `solve_protocol` from inside their library's callback, evaluation time excluded.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from benchmarks.budgets import Budget
from benchmarks.harness import Measurement, Trial, require
from benchmarks.solve_protocol import ENV_ID, EvalRecorder, solve_metrics

SB3_ZOO_CARTPOLE = {
    "learning_rate": 2.3e-3,
    "batch_size": 64,
    "buffer_size": 100_000,
    "learning_starts": 1_000,
    "gamma": 0.99,
    "target_update_interval": 10,
    "train_freq": 256,
    "gradient_steps": 128,
    "exploration_fraction": 0.16,
    "exploration_final_eps": 0.04,
    "policy_kwargs": {"net_arch": [256, 256]},
}

TIANSHOU_CARTPOLE = {
    "lr": 1e-3,
    "batch_size": 64,
    "num_train_envs": 10,
    "gamma": 0.9,
    "n_step": 3,
    "target_update_freq": 320,
    "buffer_size": 20_000,
    "eps_train": 0.1,
    "collect_env_steps": 10,
    "hidden_sizes": [128, 128, 128],
}


def sb3_solve(budget: Budget) -> Callable[[], Trial]:
    """SB3 DQN; an SB3 BaseCallback evaluates every `budget.eval_every` steps."""

    def setup() -> Trial:
        require("stable_baselines3")
        import gymnasium as gym
        from stable_baselines3 import DQN
        from stable_baselines3.common.callbacks import BaseCallback

        class Evaluate(BaseCallback):
            def __init__(self, recorder: EvalRecorder) -> None:
                super().__init__()
                self.recorder = recorder

            def _on_step(self) -> bool:
                self.recorder.maybe_evaluate(self.num_timesteps)
                return True

        def trial(seed: int) -> Measurement:
            model = DQN("MlpPolicy", gym.make(ENV_ID), seed=seed, device="cpu", **SB3_ZOO_CARTPOLE)
            recorder = EvalRecorder(
                lambda obs: model.predict(obs, deterministic=True)[0],
                budget.eval_every,
                budget.eval_episodes,
            )
            model.learn(budget.solve_steps, callback=Evaluate(recorder))
            recorder.finish(min(model.num_timesteps, budget.solve_steps))  # SB3 overshoots
            metrics = solve_metrics(recorder.curve, budget.solve_threshold)
            return Measurement(metrics, recorder.curve)

        return trial

    return setup


def tianshou_solve(budget: Budget) -> Callable[[], Trial]:
    """Tianshou DQN with its off-policy trainer; its `training_fn` hook runs the evaluation."""

    def setup() -> Trial:
        require("tianshou")
        import gymnasium as gym
        import tianshou as ts
        import torch
        from tianshou.algorithm.modelfree.dqn import DiscreteQLearningPolicy
        from tianshou.algorithm.optim import AdamOptimizerFactory
        from tianshou.data import Collector, VectorReplayBuffer
        from tianshou.trainer import OffPolicyTrainerParams
        from tianshou.utils.net.common import Net

        hp = TIANSHOU_CARTPOLE

        def trial(seed: int) -> Measurement:
            torch.manual_seed(seed)
            np.random.seed(seed)
            n_envs = hp["num_train_envs"]
            envs = ts.env.DummyVectorEnv([lambda: gym.make(ENV_ID) for _ in range(n_envs)])
            envs.seed(seed)
            probe = gym.make(ENV_ID)
            net = Net(state_shape=(4,), action_shape=2, hidden_sizes=hp["hidden_sizes"])
            policy = DiscreteQLearningPolicy(
                model=net, action_space=probe.action_space, eps_training=hp["eps_train"]
            )
            algorithm = ts.algorithm.DQN(
                policy=policy,
                optim=AdamOptimizerFactory(lr=hp["lr"]),
                gamma=hp["gamma"],
                n_step_return_horizon=hp["n_step"],
                target_update_freq=hp["target_update_freq"],
            )
            collector = Collector(
                algorithm,
                envs,
                VectorReplayBuffer(hp["buffer_size"], n_envs),
                exploration_noise=True,
            )

            def act(obs: np.ndarray) -> np.ndarray:
                with torch.no_grad():
                    logits, _ = net(obs)
                return logits.argmax(dim=1).cpu().numpy()

            recorder = EvalRecorder(act, budget.eval_every, budget.eval_episodes)
            algorithm.run_training(
                OffPolicyTrainerParams(
                    training_collector=collector,
                    max_epochs=1,
                    epoch_num_steps=budget.solve_steps,
                    collection_step_num_env_steps=hp["collect_env_steps"],
                    batch_size=hp["batch_size"],
                    update_step_num_gradient_steps_per_sample=1 / hp["collect_env_steps"],
                    training_fn=lambda _epoch, env_step: recorder.maybe_evaluate(env_step),
                    verbose=False,
                    show_progress=False,
                )
            )
            recorder.finish(budget.solve_steps)
            metrics = solve_metrics(recorder.curve, budget.solve_threshold)
            return Measurement(metrics, recorder.curve)

        return trial

    return setup
