"""Shared by the offline tests: a CartPole dataset of a hand-written policy, epsilon-greedy,
written with dqnlib's own Minari writer (no run needed)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dqnlib.offline.record import RawEpisode, write_dataset


def balance(obs: np.ndarray) -> int:
    """Push the cart toward where the pole falls: right when angle + angular velocity > 0."""
    return int(obs[2] + obs[3] > 0)


def cartpole_dataset(dataset_id: str, episodes: int, epsilon: float, seed: int = 0) -> float:
    """Record ``episodes`` CartPole-v1 episodes of ``balance`` with random actions at rate
    ``epsilon`` as ``dataset_id`` (under ``MINARI_DATASETS_PATH``); their mean return."""
    env = gym.make("CartPole-v1")
    rng = np.random.default_rng(seed)
    played = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        episode = RawEpisode([obs], [], [], [], [])
        done = False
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
    provenance = {"policy": "balance", "epsilon": epsilon, "episodes": episodes, "seed": seed}
    spaces = env.observation_space, env.action_space
    write_dataset(dataset_id, played, "CartPole-v1", *spaces, provenance, "balance, epsilon")
    return float(np.mean([sum(e.rewards) for e in played]))
