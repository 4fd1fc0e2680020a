"""A scripted picking controller: proof that the task is physically solvable from every start."""

from __future__ import annotations

import numpy as np

from dqnlib.envs.pick.env import (
    CLOSE,
    MINUS_X,
    MINUS_Y,
    MINUS_YAW,
    MINUS_Z,
    OBS_LAYOUT,
    OPEN,
    PLUS_X,
    PLUS_Y,
    PLUS_YAW,
    PLUS_Z,
    STAY,
    PickEnv,
)


class ScriptedPicker:
    """Maps a vector observation of ``PickEnv`` to an action; stateless, so it works from any start.

    Turn the tool to the object's grasp yaw (rising first when low), align the target over the
    object (rising first when low and off to the side), descend with
    the gripper open towards the object's centre height, but no lower than keeps the fingertips
    ``table_clearance`` above the table, wait for the tool to reach its target (it trails the
    target where a step is faster than the tool's speed limit), close, wait for both pads to
    touch, lift.

    The target moves on a ``step_size`` grid that need not pass through the object's centre (from
    the far start's home height it reaches 0.02 or 0.01 m, not a 30 mm cube's centre at 0.015 m),
    and the fingertips hang ``fingertip_offset`` below the tool point: a target at 0.01 m would
    press them 2 mm into the table (a real press, 6-24 N, rightly penalised as stuck).

    Args:
        step_size: the environment's target step (m).
        max_opening: the gripper's full opening (m).
        clearance: height above the object's centre below which it does not move sideways
            far from the object (m).
        fingertip_offset: depth of the fingertips below the tool point (m),
            ``RobotSpec.fingertip_offset``.
        table_height: height of the table's surface (m).
        table_clearance: smallest gap kept between the fingertips and the table (m).
        yaw_step: the environment's turn per yaw action (rad).
        arrival: distance from the tool point to its target within which it counts as
            arrived, to close (m); the tool normally trails a moving target by a few mm.
    """

    def __init__(
        self,
        step_size: float = 0.01,
        max_opening: float = 0.05,
        clearance: float = 0.05,
        *,
        fingertip_offset: float = 0.012,
        table_height: float = 0.0,
        table_clearance: float = 0.002,
        yaw_step: float = np.pi / 24,
        arrival: float = 0.005,
    ) -> None:
        if not step_size > 0:
            raise ValueError(f"step_size must be > 0, got {step_size}")
        if not fingertip_offset >= 0:
            raise ValueError(f"fingertip_offset must be >= 0, got {fingertip_offset}")
        if not table_clearance >= 0:
            raise ValueError(f"table_clearance must be >= 0, got {table_clearance}")
        self.step_size = step_size
        self.max_opening = max_opening
        self.clearance = clearance
        self.fingertip_offset = fingertip_offset
        self.table_height = table_height
        self.table_clearance = table_clearance
        self.yaw_step = yaw_step
        self.arrival = arrival

    @classmethod
    def for_env(cls, env: PickEnv) -> ScriptedPicker:
        """A picker matched to a ``PickEnv``'s step, gripper and fingertips.

        Args:
            env: the ``PickEnv`` it will drive.
        """
        spec = env.robot_spec
        return cls(
            step_size=env.step_size,
            max_opening=spec.max_opening,
            fingertip_offset=spec.fingertip_offset,
            yaw_step=env.yaw_step,
        )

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
        turn = float(o[OBS_LAYOUT["object_yaw"]][0] - o[OBS_LAYOUT["target_yaw"]][0])
        if abs(turn) > self.yaw_step / 2:
            if target[2] < obj[2] + self.clearance:
                return PLUS_Z  # turn clear of the object
            return PLUS_YAW if turn > 0 else MINUS_YAW
        dx, dy = obj[0] - target[0], obj[1] - target[1]
        if max(abs(dx), abs(dy)) > half:
            if target[2] < obj[2] + self.clearance and np.hypot(dx, dy) > 1.5 * self.step_size:
                return PLUS_Z
            if abs(dx) >= abs(dy):
                return PLUS_X if dx > 0 else MINUS_X
            return PLUS_Y if dy > 0 else MINUS_Y
        lowest = self.table_height + self.table_clearance + self.fingertip_offset
        if target[2] > obj[2] + half and target[2] - self.step_size >= lowest - 1e-9:
            return MINUS_Z
        if np.linalg.norm(o[OBS_LAYOUT["tool"]] - target) > self.arrival:
            return STAY  # the tool is still on its way down
        return CLOSE
