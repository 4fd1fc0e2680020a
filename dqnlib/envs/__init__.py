"""Environments bundled with dqnlib. Importing this package does not import MuJoCo."""

from __future__ import annotations

import gymnasium as gym

PICK_ID = "dqnlib/Pick-v0"
PICK_IMAGE_ID = "dqnlib/PickImage-v0"
_ENTRY_POINT = "dqnlib.envs.pick.env:PickEnv"


def register_envs() -> None:
    """Register ``dqnlib/Pick-v0`` (vector) and ``dqnlib/PickImage-v0`` (84x84 images).

    Safe to call more than once. MuJoCo is imported only when an environment is made.
    """
    if PICK_ID not in gym.registry:
        gym.register(id=PICK_ID, entry_point=_ENTRY_POINT, kwargs={"observation": "vector"})
    if PICK_IMAGE_ID not in gym.registry:
        gym.register(id=PICK_IMAGE_ID, entry_point=_ENTRY_POINT, kwargs={"observation": "image"})


__all__ = ["PICK_ID", "PICK_IMAGE_ID", "register_envs"]
