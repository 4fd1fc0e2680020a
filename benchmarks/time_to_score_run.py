"""One time-to-score run: a library trains on an env with its own loop until a confirmed hit.

    python -m benchmarks.time_to_score_run CONTENDER ENV_ID SEED

CONTENDER: ``dqnlib:PRESET``, ``sb3-dqn``, ``sb3-qrdqn`` or ``tianshou-dqn`` (settings in
`benchmarks.peer_settings`). Evaluations follow `benchmarks.score_protocol` and are printed
as JSON lines; the process exits at once after a hit. Run it through
`benchmarks.time_to_score`, which times it from the spawn.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import numpy as np

from benchmarks.score_protocol import TASKS, ScoreWatch, Task, report_end


def _hit_exit() -> None:
    sys.stdout.flush()
    os._exit(0)  # the driver has the hit's line; nothing the library does after it counts


def run_dqnlib(preset: str, task: Task, seed: int) -> None:
    """A dqnlib preset through the trainer the CLI builds, the watch as a callback."""
    from dqnlib import build_trainer
    from dqnlib.config import config_from_dict, merge
    from dqnlib.presets import preset_overrides
    from dqnlib.training.callbacks import Callback

    config = config_from_dict(
        merge(preset_overrides(task.env_id, preset), {"env_id": task.env_id, "seed": seed})
    )
    holder: list = []
    watch = ScoreWatch(task, lambda obs: holder[0].agent.predict(obs))

    class Watch(Callback):
        def on_step(self, trainer) -> None:
            if watch.maybe_evaluate(trainer.state.step):
                _hit_exit()

    trainer = build_trainer(config, callbacks=[Watch()], progress=False)
    holder.append(trainer)
    trainer.run()
    report_end(trainer.state.step)


def _sb3_kwargs(kwargs: dict) -> dict:
    rate = kwargs.get("learning_rate")
    if isinstance(rate, tuple):  # the zoo's lin_x: x * progress remaining
        start = rate[1]
        kwargs = kwargs | {"learning_rate": lambda remaining: remaining * start}
    return kwargs


def run_sb3(algorithm: str, task: Task, seed: int) -> None:
    """SB3's DQN or sb3-contrib's QR-DQN with the zoo's settings; a BaseCallback watches."""
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback

    from benchmarks.peer_settings import ZOO_DQN, ZOO_QRDQN

    if algorithm == "dqn":
        from stable_baselines3 import DQN

        steps, kwargs, algorithm_class = *ZOO_DQN[task.env_id], DQN
    else:
        from sb3_contrib import QRDQN

        steps, kwargs, algorithm_class = *ZOO_QRDQN[task.env_id], QRDQN
    model = algorithm_class(
        "MlpPolicy", gym.make(task.env_id), seed=seed, device="cpu", **_sb3_kwargs(kwargs)
    )
    watch = ScoreWatch(task, lambda obs: model.predict(obs, deterministic=True)[0])

    class Watch(BaseCallback):
        def _on_step(self) -> bool:
            if watch.maybe_evaluate(self.num_timesteps):
                _hit_exit()
            return True

    model.learn(steps, callback=Watch())
    report_end(model.num_timesteps)


def run_tianshou(task: Task, seed: int) -> None:
    """Tianshou's DQN with its own example's settings; its training hook watches."""
    import gymnasium as gym
    import tianshou as ts
    import torch
    from tianshou.algorithm.modelfree.dqn import DiscreteQLearningPolicy
    from tianshou.algorithm.optim import AdamOptimizerFactory
    from tianshou.data import Collector, VectorReplayBuffer
    from tianshou.trainer import OffPolicyTrainerParams
    from tianshou.utils.net.common import Net

    from benchmarks.peer_settings import TIANSHOU_DQN, tianshou_epsilon

    hp = TIANSHOU_DQN[task.env_id]
    torch.manual_seed(seed)
    np.random.seed(seed)
    n_envs = hp["num_train_envs"]
    envs = ts.env.DummyVectorEnv([lambda: gym.make(task.env_id) for _ in range(n_envs)])
    envs.seed(seed)
    probe = gym.make(task.env_id)
    dueling = hp["dueling"]
    net = Net(
        state_shape=probe.observation_space.shape,
        action_shape=int(probe.action_space.n),
        hidden_sizes=hp["hidden_sizes"],
        dueling_param=(
            ({"hidden_sizes": dueling[0]}, {"hidden_sizes": dueling[1]}) if dueling else None
        ),
    )
    policy = DiscreteQLearningPolicy(
        model=net, action_space=probe.action_space, eps_training=tianshou_epsilon(hp["eps"], 0)
    )
    algorithm = ts.algorithm.DQN(
        policy=policy,
        optim=AdamOptimizerFactory(lr=hp["lr"]),
        gamma=hp["gamma"],
        n_step_return_horizon=hp["n_step"],
        target_update_freq=hp["target_update_freq"],
    )
    collector = Collector(
        algorithm, envs, VectorReplayBuffer(hp["buffer_size"], n_envs), exploration_noise=True
    )

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            q, _ = net(obs)
        return q.argmax(dim=1).cpu().numpy()

    watch = ScoreWatch(task, act)

    def training_fn(_epoch: int, env_step: int) -> None:
        policy.set_eps_training(tianshou_epsilon(hp["eps"], env_step))
        if watch.maybe_evaluate(env_step):
            _hit_exit()

    collector.reset()
    collector.collect(n_step=hp["batch_size"] * n_envs)  # the examples' warm-up
    algorithm.run_training(
        OffPolicyTrainerParams(
            training_collector=collector,
            max_epochs=1,
            epoch_num_steps=hp["steps"],
            collection_step_num_env_steps=hp["collect_env_steps"],
            batch_size=hp["batch_size"],
            update_step_num_gradient_steps_per_sample=hp["updates_per_env_step"],
            training_fn=training_fn,
            verbose=False,
            show_progress=False,
        )
    )
    report_end(hp["steps"])


RUNNERS: dict[str, Callable[[str, Task, int], None]] = {
    "dqnlib": lambda arg, task, seed: run_dqnlib(arg, task, seed),
    "sb3-dqn": lambda _arg, task, seed: run_sb3("dqn", task, seed),
    "sb3-qrdqn": lambda _arg, task, seed: run_sb3("qrdqn", task, seed),
    "tianshou-dqn": lambda _arg, task, seed: run_tianshou(task, seed),
}


def main(argv: list[str] | None = None) -> int:
    """Run one contender on one env and seed."""
    contender, env_id, seed = argv if argv is not None else sys.argv[1:]
    name, _, arg = contender.partition(":")
    if name not in RUNNERS or env_id not in TASKS:
        print(f"unknown contender {contender!r} or env {env_id!r}", file=sys.stderr)
        return 2
    RUNNERS[name](arg, TASKS[env_id], int(seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
