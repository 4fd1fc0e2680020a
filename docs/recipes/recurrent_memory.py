"""R2D2 on a partially observed env: Acrobot without its angular velocities (one line), the
sequence layout the preset derives from the env, and a greedy policy that carries its
LSTM state through each episode."""

import gymnasium as gym

import dqnlib
from dqnlib import build_trainer
from dqnlib.envs.make import make_env
from dqnlib.evaluation import evaluate
from dqnlib.replay.sequence_replay import SequenceReplay
from dqnlib.wrappers import hide_velocities

if __name__ == "__main__":
    print(hide_velocities(gym.make("Acrobot-v1")).observation_space)  # 4 of the 6 entries

    # The same env by name, for the CLI and the presets: dqnlib/Partial-v0 hides the velocities.
    env_kwargs = 'env_kwargs={"env": "Acrobot-v1"}'
    config = dqnlib.resolve_config(
        "dqnlib/Partial-v0", "r2d2", seed=0, steps=400,
        overrides=[env_kwargs, "network.hidden_sizes=[32]", "network.recurrent_size=16",
                   "train.learning_starts=300", "train.batch_size=4", "eval.every_steps=0"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    layout = trainer.replay.layout  # Acrobot's 500-step episodes: R2D2's 80 / 40 / 40
    assert isinstance(trainer.replay, SequenceReplay) and (layout.length, layout.burn_in) == (
        80,
        40,
    )
    trainer.run()
    agent = trainer.agent
    batch = trainer.replay.sample(2)
    assert batch.mask.shape == (2, 120) and batch.state.shape == (2, 32)  # LSTM: h and c of 16
    print(f"sequences of {batch.obs.shape[1] - 1} step slots, state {batch.state.shape[1]} wide, "
          f"{agent.num_updates} updates")  # fmt: skip

    # predict carries its own state per row; evaluate resets it before each episode.
    env = make_env("dqnlib/Partial-v0", env="Acrobot-v1")
    returns = evaluate(agent.predict, env, 2, seed=1, reset=agent.reset_predict)
    print(f"greedy returns after {config.train.total_steps} steps (far from solved): {returns}")
