"""A scripted picking controller: proof that the task is physically solvable from every start."""

from __future__ import annotations

import numpy as np

from dqnlib.envs.pick.env import (
    CLOSE,
    MINUS_X,
    MINUS_Y,
    MINUS_Z,
    OBS_LAYOUT,
    OPEN,
    PLUS_X,
    PLUS_Y,
    PLUS_Z,
    STAY,
)


class ScriptedPicker:
    """Maps a vector observation of ``PickEnv`` to an action; stateless, so it works from any start.

    Align the target over the object (rising first when low and off to the side), descend to the
    object's centre height with the gripper open, close, wait for both pads to touch, lift.

    Args:
        step_size: the environment's target step (m).
        max_opening: the gripper's full opening (m).
        clearance: height above the object's centre below which it does not move sideways
            far from the object (m).
    """

    def __init__(
        self, step_size: float = 0.01, max_opening: float = 0.05, clearance: float = 0.05
    ) -> None:
        if not step_size > 0:
            raise ValueError(f"step_size must be > 0, got {step_size}")
        self.step_size = step_size
        self.max_opening = max_opening
        self.clearance = clearance

    def __call__(self, observation: np.ndarray) -> int:
        """Return the action for one observation."""
        o = np.asarray(observation, dtype=float)
        if o.shape != (OBS_LAYOUT["finger_contacts"].stop,):
            raise ValueError(f"observation must be a PickEnv vector observation, got {o.shape}")
        target, obj = o[OBS_LAYOUT["target"]], o[OBS_LAYOUT["object_pos"]]
        opening = float(o[OBS_LAYOUT["opening"]][0])
        closed = o[OBS_LAYOUT["closed_command"]][0] > 0.5
        both = bool(np.all(o[OBS_LAYOUT["finger_contacts"]] > 0.5))
        half = self.step_size / 2
        if closed:
            if both:
                return PLUS_Z
            return OPEN if opening < 0.004 else STAY
        if opening < self.max_opening - 0.005:
            return STAY  # still opening
        dx, dy = obj[0] - target[0], obj[1] - target[1]
        if max(abs(dx), abs(dy)) > half:
            if target[2] < obj[2] + self.clearance and np.hypot(dx, dy) > 1.5 * self.step_size:
                return PLUS_Z
            if abs(dx) >= abs(dy):
                return PLUS_X if dx > 0 else MINUS_X
            return PLUS_Y if dy > 0 else MINUS_Y
        if target[2] > obj[2] + half:
            return MINUS_Z
        return CLOSE
