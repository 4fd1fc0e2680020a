"""Environments bundled with dqnlib. Importing this package does not import MuJoCo."""

from __future__ import annotations

import gymnasium as gym

PICK_ID = "dqnlib/Pick-v1"
PICK_IMAGE_ID = "dqnlib/PickImage-v1"
PICK_IMAGE_PROPRIO_ID = "dqnlib/PickImageProprio-v1"
_ENTRY_POINT = "dqnlib.envs.pick.env:PickEnv"


def register_envs() -> None:
    """Register ``dqnlib/Pick-v1`` (vector), ``dqnlib/PickImage-v1`` (84x84 RGB images) and
    ``dqnlib/PickImageProprio-v1`` (a Dict of those images and the robot's own state).

    Safe to call more than once. MuJoCo is imported only when an environment is made.
    """
    if PICK_ID not in gym.registry:
        gym.register(id=PICK_ID, entry_point=_ENTRY_POINT, kwargs={"observation": "vector"})
    if PICK_IMAGE_ID not in gym.registry:
        gym.register(id=PICK_IMAGE_ID, entry_point=_ENTRY_POINT, kwargs={"observation": "image"})
    if PICK_IMAGE_PROPRIO_ID not in gym.registry:
        gym.register(
            id=PICK_IMAGE_PROPRIO_ID,
            entry_point=_ENTRY_POINT,
            kwargs={"observation": "image+proprio"},
        )


__all__ = ["PICK_ID", "PICK_IMAGE_ID", "PICK_IMAGE_PROPRIO_ID", "register_envs"]
