"""Offline DQN from a Minari dataset: record episodes of a policy into a dataset, then learn
from it alone with discrete CQL (no env step while learning; the env only evaluates).

Any policy can write a dataset through ``write_dataset`` (``dqnlib dataset RUN_DIR`` records a
trained run's network the same way); ``resolve_offline_config`` is ``dqnlib offline``'s
config: the preset, ``offline.dataset`` and steps counted in gradient steps.
"""

import os
import tempfile

import gymnasium as gym
import numpy as np
import pandas as pd

from dqnlib import build_trainer
from dqnlib.offline.dataset import load_dataset
from dqnlib.offline.record import RawEpisode, write_dataset
from dqnlib.presets.offline import resolve_offline_config


def balance(obs: np.ndarray) -> int:
    """A fair CartPole policy: push toward where the pole falls."""
    return int(obs[2] + obs[3] > 0)


def record(dataset_id: str, episodes: int, epsilon: float) -> float:
    """``episodes`` episodes of ``balance`` with a random action at rate ``epsilon``."""
    env, rng, played = gym.make("CartPole-v1"), np.random.default_rng(0), []
    for i in range(episodes):
        obs, _ = env.reset(seed=i)
        episode, done = RawEpisode([obs], [], [], [], []), False
        while not done:
            action = int(rng.integers(2)) if rng.random() < epsilon else balance(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            episode.observations.append(obs)
            episode.actions.append(action)
            episode.rewards.append(float(reward))
            episode.terminations.append(terminated)
            episode.truncations.append(truncated)
            done = terminated or truncated
        played.append(episode)
    provenance = {"policy": "balance", "epsilon": epsilon, "episodes": episodes}
    spaces = env.observation_space, env.action_space
    write_dataset(dataset_id, played, "CartPole-v1", *spaces, provenance, "balance, epsilon")
    return float(np.mean([sum(e.rewards) for e in played]))


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["MINARI_DATASETS_PATH"] = os.path.join(tmp, "datasets")
        data_mean = record("cartpole/balance-v0", episodes=20, epsilon=0.5)
        steps = load_dataset("cartpole/balance-v0").transitions
        print(f"dataset: {steps} steps, mean {data_mean:.1f}")
        config = resolve_offline_config(
            "cartpole/balance-v0", "CartPole-v1", "cql", steps=1000,
            overrides=["network.hidden_sizes=[64]", "agent.lr=1e-3", "eval.every_steps=500",
                       "eval.episodes=5"],
        )  # fmt: skip
        build_trainer(config, os.path.join(tmp, "run"), progress=False).run()
        evals = pd.read_csv(os.path.join(tmp, "run", "eval.csv"))
        print(evals[["step", "mean_return"]].to_string(index=False))
        # Half the data's actions are random; CQL's greedy policy keeps to what the data did well.
        assert evals.mean_return.max() > 2 * data_mean, (evals.mean_return.max(), data_mean)
