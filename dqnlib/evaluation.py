"""Greedy evaluation of a policy on a (non-vector) gymnasium environment."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


def evaluate(policy: Policy, env: gym.Env, episodes: int, seed: int | None = None) -> list[float]:
    """Undiscounted returns of ``episodes`` episodes of ``policy`` (a batch -> actions function).

    The first reset takes ``seed`` and later resets continue its random stream, so the same seed
    gives the same start states.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        total, done = 0.0, False
        while not done:
            action = policy(np.asarray(obs)[None])[0]
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns
