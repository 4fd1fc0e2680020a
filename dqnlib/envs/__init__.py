"""Environments bundled with dqnlib. Importing this package does not import MuJoCo."""

from __future__ import annotations

import gymnasium as gym

PICK_ID = "dqnlib/Pick-v1"
PICK_IMAGE_ID = "dqnlib/PickImage-v1"
PICK_IMAGE_PROPRIO_ID = "dqnlib/PickImageProprio-v1"
_ENTRY_POINT = "dqnlib.envs.pick.env:PickEnv"
RECALL_ID = "dqnlib/Recall-v0"
RECALL_DELAY_ID = "dqnlib/RecallDelay-v0"
PARTIAL_ID = "dqnlib/Partial-v0"
CARTPOLE_NO_VELOCITY_ID = "dqnlib/CartPoleNoVelocity-v1"
_MEMORY = {
    RECALL_ID: ("dqnlib.envs.memory:RecallEnv", {"delay": 4}, 5),
    RECALL_DELAY_ID: ("dqnlib.envs.memory:RecallEnv", {"delay": 5, "max_delay": 30}, 31),
    PARTIAL_ID: ("dqnlib.wrappers.partial:make_partial", {"env": "CartPole-v1"}, None),
    CARTPOLE_NO_VELOCITY_ID: ("dqnlib.wrappers.partial:make_partial", {"env": "CartPole-v1"}, 500),
}


def register_envs() -> None:
    """Register ``dqnlib/Pick-v1`` (vector), ``dqnlib/PickImage-v1`` (84x84 RGB images) and
    ``dqnlib/PickImageProprio-v1`` (a Dict of those images and the robot's own state); the
    memory tasks ``dqnlib/Recall-v0`` (a bit recalled 4 steps later) and
    ``dqnlib/RecallDelay-v0`` (after 5 to 30 steps); ``dqnlib/Partial-v0`` (kwargs ``env``
    and ``keep``: any vector env observed in part) and ``dqnlib/CartPoleNoVelocity-v1``.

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
    for env_id, (entry_point, kwargs, limit) in _MEMORY.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, kwargs=kwargs, max_episode_steps=limit)


__all__ = [
    "CARTPOLE_NO_VELOCITY_ID",
    "PARTIAL_ID",
    "PICK_ID",
    "PICK_IMAGE_ID",
    "PICK_IMAGE_PROPRIO_ID",
    "RECALL_DELAY_ID",
    "RECALL_ID",
    "register_envs",
]
