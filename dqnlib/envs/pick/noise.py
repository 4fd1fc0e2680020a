"""Sensor noise per channel of the vector observation, at the levels of a real cell's sensors.

Only measured channels are noisy: never the binary flags (``closed_command``,
``finger_contacts``) nor the command the controller itself set (``target``, ``target_yaw``),
which a real controller knows exactly. ``SENSOR_NOISE`` holds each measured channel's
standard deviation, chosen for the kind of sensor a cell would have:

- ``joint_pos`` 1e-4 rad, ``joint_vel`` 2e-3 rad/s: an industrial arm's joint encoders (far
  finer than this) and the speed differentiated from them;
- ``tool`` 2e-4 m: the tool point from the arm's forward kinematics;
- ``opening`` 2e-4 m: a Hand-E-class gripper's position reading (0.2 mm resolution);
- ``gripper_current`` 0.02 (of the current at full force): its motor current reading;
- ``object_pos``, ``object_rel`` 2e-3 m, ``object_quat`` 0.01, ``object_yaw`` 0.02 rad,
  ``object_extents`` 1e-3 m: a camera's pose and size estimate of the object at half a metre.
"""

from __future__ import annotations

import numpy as np

from dqnlib.envs.pick.observation import OBS_SIZE, SENSOR_LAYOUT, SENSOR_SIZE

COMMAND_FIELDS = ("target", "target_yaw", "closed_command")
FLAG_FIELDS = ("closed_command", "finger_contacts")
SENSOR_NOISE: dict[str, float] = {
    "joint_pos": 1e-4,
    "joint_vel": 2e-3,
    "tool": 2e-4,
    "opening": 2e-4,
    "gripper_current": 0.02,
    "object_pos": 2e-3,
    "object_quat": 0.01,
    "object_rel": 2e-3,
    "object_yaw": 0.02,
    "object_extents": 1e-3,
}


def _mask(fields: tuple[str, ...]) -> np.ndarray:
    mask = np.zeros(SENSOR_SIZE, bool)
    for name in fields:
        mask[SENSOR_LAYOUT[name]] = True
    return mask


SENSOR_COMMAND_MASK = _mask(COMMAND_FIELDS)
"""The command's positions in the sensor vector."""
COMMAND_MASK = SENSOR_COMMAND_MASK[:OBS_SIZE]
"""The command's positions in the vector observation."""


def channel_noise(uniform: float, sensor: bool) -> np.ndarray:
    """The standard deviation of the noise on each value of the sensor vector
    (``observation.SENSOR_LAYOUT``: the vector observation's values, then the extra sensors).

    Args:
        uniform: a standard deviation for every measured channel.
        sensor: add ``SENSOR_NOISE``'s levels (in quadrature with ``uniform``).

    Returns:
        A ``SENSOR_SIZE`` array, 0 on the flags and the command.
    """
    measured = ~_mask(COMMAND_FIELDS + FLAG_FIELDS)
    variance = np.where(measured, uniform**2, 0.0)
    if sensor:
        for name, level in SENSOR_NOISE.items():
            variance[SENSOR_LAYOUT[name]] += level**2
    return np.sqrt(variance)
