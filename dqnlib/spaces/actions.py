"""Action spaces: where the env's action indices start."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def action_offset(action_space: gym.Space) -> int | np.ndarray | None:
    """What to add to the agent's action indices 0..n-1 for ``action_space`` (its
    ``start``: an int for Discrete, an array for MultiDiscrete), or None when it is 0.

    Args:
        action_space: The env's action space.

    Returns:
        The offset, or None.
    """
    start = getattr(action_space, "start", None)
    if start is None or not np.any(start):
        return None
    return int(start) if np.ndim(start) == 0 else np.asarray(start)
