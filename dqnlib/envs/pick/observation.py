"""The picking env's observations: the vector layout, the robot's own part of it, and the
sensors a real cell has (``observation="deployable"``)."""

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


# Measured beside the vector, after it: the gripper motor's current as a share of its current
# at full force (the Hand-E reports its motor current; it has no pad sensors).
_SENSOR_EXTRA = (("gripper_current", 1),)


def _layout(fields: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    out, start = {}, 0
    for name, size in fields:
        out[name] = slice(start, start + size)
        start += size
    return out


OBS_LAYOUT: dict[str, slice] = _layout(_FIELDS)
OBS_SIZE = sum(size for _, size in _FIELDS)
SENSOR_LAYOUT: dict[str, slice] = _layout(_FIELDS + _SENSOR_EXTRA)
"""Every measured and commanded value: the vector observation's fields, then the extra ones."""
SENSOR_SIZE = OBS_SIZE + sum(size for _, size in _SENSOR_EXTRA)


def sensor_index(fields: tuple[str, ...]) -> np.ndarray:
    """The positions of ``fields`` in the ``SENSOR_LAYOUT`` vector, in order."""
    return np.concatenate([np.arange(SENSOR_SIZE)[SENSOR_LAYOUT[name]] for name in fields])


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
PROPRIO_INDEX = sensor_index(PROPRIO_FIELDS)
PROPRIO_SIZE = len(PROPRIO_INDEX)

# What a real cell measures of itself (observation="deployable", beside the cell camera's
# image): the arm's proprioception, its own command, the gripper's width and motor current;
# no object state and no pad contacts.
DEPLOYABLE_FIELDS = (*(f for f in PROPRIO_FIELDS if f != "finger_contacts"), "gripper_current")
DEPLOYABLE_INDEX = sensor_index(DEPLOYABLE_FIELDS)
DEPLOYABLE_SIZE = len(DEPLOYABLE_INDEX)
OBSERVATIONS = ("vector", "image", "image+proprio", "deployable")
PROPRIO_FIELDS_OF = {"image+proprio": PROPRIO_FIELDS, "deployable": DEPLOYABLE_FIELDS}
"""The ``proprio`` part's fields, per observation mode with one."""
PROPRIO_OF = {"image+proprio": PROPRIO_INDEX, "deployable": DEPLOYABLE_INDEX}
"""The ``proprio`` part's positions in the sensor vector, per observation mode with one."""
