"""The picking env's observations: the vector layout, and the robot's own part of it."""

from __future__ import annotations

import numpy as np

# Layout of the vector observation (float32).
_FIELDS = (
    ("joint_pos", 6),
    ("joint_vel", 6),
    ("tool", 3),
    ("target", 3),
    ("target_yaw", 1),
    ("opening", 1),
    ("closed_command", 1),
    ("object_pos", 3),
    ("object_quat", 4),
    ("object_rel", 3),
    ("object_yaw", 1),
    ("object_extents", 3),
    ("finger_contacts", 2),
)


def _layout() -> dict[str, slice]:
    out, start = {}, 0
    for name, size in _FIELDS:
        out[name] = slice(start, start + size)
        start += size
    return out


OBS_LAYOUT: dict[str, slice] = _layout()
OBS_SIZE = sum(size for _, size in _FIELDS)

# What the robot knows of itself, beside its camera images (observation="image+proprio").
PROPRIO_FIELDS = (
    "joint_pos",
    "joint_vel",
    "tool",
    "target",
    "target_yaw",
    "opening",
    "closed_command",
    "finger_contacts",
)
PROPRIO_INDEX = np.concatenate([np.arange(OBS_SIZE)[OBS_LAYOUT[name]] for name in PROPRIO_FIELDS])
PROPRIO_SIZE = len(PROPRIO_INDEX)
OBSERVATIONS = ("vector", "image", "image+proprio")
