"""Partial observability in one line: keep some entries of a vector observation, hide the
rest (an env's velocities, say), so a memoryless agent no longer sees the whole state."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

VELOCITY_FREE = {
    "CartPole": (0, 2),
    "Acrobot": (0, 1, 2, 3),
    "MountainCar": (0,),
    "LunarLander": (0, 1, 4, 6, 7),
}
"""The entries of each classic-control env's observation that are no velocity (CartPole:
cart position and pole angle; Acrobot: the joint angles' cosines and sines; MountainCar:
the position; LunarLander: position, angle and leg contacts)."""


class KeepObservation(gym.ObservationWrapper):
    """Observe only the entries ``keep`` of a 1-D ``Box`` observation, in that order.

    Args:
        env: An env with a 1-D ``Box`` observation space.
        keep: The indices kept (each once, within the observation).

    Raises:
        ValueError: If the space is no 1-D Box or an index is out of range or repeated.
    """

    def __init__(self, env: gym.Env, keep: Sequence[int]) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"KeepObservation needs a 1-D Box observation space, got {space}")
        indices = [int(i) for i in keep]
        size = space.shape[0]
        if not indices or len(set(indices)) != len(indices):
            raise ValueError(f"keep must name distinct indices, got {list(keep)}")
        if min(indices) < 0 or max(indices) >= size:
            raise ValueError(f"keep indices must be in [0, {size}), got {indices}")
        self.keep = np.array(indices, dtype=np.int64)
        self.observation_space = gym.spaces.Box(
            space.low[self.keep], space.high[self.keep], dtype=space.dtype
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """The kept entries.

        Args:
            observation: The env's observation.

        Returns:
            ``observation[keep]``.
        """
        return np.asarray(observation)[self.keep]


def hide_velocities(env: gym.Env) -> KeepObservation:
    """``env`` without the velocities in its observation (the envs of ``VELOCITY_FREE``).

    Args:
        env: A CartPole, Acrobot, MountainCar or LunarLander env.

    Returns:
        The wrapped env.

    Raises:
        ValueError: If the env is not one whose velocities are known.
    """
    name = env.spec.id.split("/")[-1].split("-")[0] if env.spec is not None else ""
    if name not in VELOCITY_FREE:
        raise ValueError(
            f"hide_velocities knows {sorted(VELOCITY_FREE)}, not {name or 'an unnamed env'!r}: "
            "use KeepObservation(env, keep) with the indices to keep"
        )
    return KeepObservation(env, VELOCITY_FREE[name])


def make_partial(env: str, keep: Sequence[int] | None = None, **kwargs: Any) -> gym.Env:
    """The entry point of ``dqnlib/Partial-v0``: ``env`` made by gymnasium, then only
    ``keep`` observed (None: its velocities hidden).

    Args:
        env: The id of the env to make.
        keep: The observation indices kept; None: ``hide_velocities``.
        **kwargs: Keyword arguments of ``env``.

    Returns:
        The wrapped env.
    """
    inner = gym.make(env, **kwargs)
    return hide_velocities(inner) if keep is None else KeepObservation(inner, keep)
