"""Synthetic CartPole-shaped transitions (obs dim 4, two actions) shared by every replay runner."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OBS_DIM = 4
BATCH_SIZE = 64


@dataclass(frozen=True)
class Transitions:
    """`n` transitions as arrays with a leading dim n (one env, so rows are consecutive steps)."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray

    def __len__(self) -> int:
        return len(self.obs)


def make_transitions(n: int, seed: int = 0) -> Transitions:
    """Random transitions; about one in 200 is terminal, as in a CartPole run."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((n + 1, OBS_DIM)).astype(np.float32)
    return Transitions(
        obs=obs[:-1],
        action=rng.integers(0, 2, size=n, dtype=np.int64),
        reward=np.ones(n, dtype=np.float32),
        next_obs=obs[1:],
        terminated=rng.random(n) < 1 / 200,
        truncated=np.zeros(n, dtype=bool),
    )


def td_errors(count: int, seed: int = 1) -> np.ndarray:
    """`count` batches of positive TD-error magnitudes, shape [count, BATCH_SIZE]."""
    rng = np.random.default_rng(seed)
    return np.abs(rng.standard_normal((count, BATCH_SIZE))).astype(np.float32) + 1e-3
