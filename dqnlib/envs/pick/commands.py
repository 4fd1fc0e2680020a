"""The picking env's action set and the Cartesian command each action moves.

An action changes the command a robot follows for one control period: the tool point's
target, its yaw about the vertical and the gripper's state. The env applies actions through
``apply_action`` and so does a bridge to a real robot (``bridge``), so both move alike.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

STAY, PLUS_X, MINUS_X, PLUS_Y, MINUS_Y, PLUS_Z, MINUS_Z, OPEN, CLOSE, PLUS_YAW, MINUS_YAW = range(
    11
)
ACTION_NAMES = ("stay", "+x", "-x", "+y", "-y", "+z", "-z", "open", "close", "+yaw", "-yaw")
__all__ = [
    "ACTION_NAMES",
    "CLOSE",
    "MINUS_X",
    "MINUS_Y",
    "MINUS_YAW",
    "MINUS_Z",
    "OPEN",
    "PLUS_X",
    "PLUS_Y",
    "PLUS_YAW",
    "PLUS_Z",
    "STAY",
    "CartesianCommand",
    "CommandLimits",
    "apply_action",
]
_MOVES = {
    PLUS_X: (1.0, 0.0, 0.0),
    MINUS_X: (-1.0, 0.0, 0.0),
    PLUS_Y: (0.0, 1.0, 0.0),
    MINUS_Y: (0.0, -1.0, 0.0),
    PLUS_Z: (0.0, 0.0, 1.0),
    MINUS_Z: (0.0, 0.0, -1.0),
}
_TURNS = {PLUS_YAW: 1.0, MINUS_YAW: -1.0}


@dataclass(frozen=True)
class CartesianCommand:
    """What the arm is asked to do for a control period.

    Attributes:
        tool_target: the tool point's target (x, y, z) in the world frame (m).
        yaw: the tool's turn about the vertical (rad; 0: the fingers close along world y).
        gripper_closed: close (True) or open (False) the gripper.
    """

    tool_target: tuple[float, float, float]
    yaw: float = 0.0
    gripper_closed: bool = False


@dataclass(frozen=True)
class CommandLimits:
    """How far an action moves a command, and the bounds it stays within.

    Attributes:
        step_size: move of the tool target per move action (m).
        yaw_step: turn per yaw action (rad).
        yaw_limit: largest yaw either way (rad).
        low, high: (x, y, z) bounds of the tool target (m).
    """

    step_size: float
    yaw_step: float
    yaw_limit: float
    low: tuple[float, float, float]
    high: tuple[float, float, float]


def apply_action(command: CartesianCommand, action: int, limits: CommandLimits) -> CartesianCommand:
    """The command after ``action`` (an index of ``ACTION_NAMES``), within ``limits``."""
    if action in _MOVES:
        moved = np.asarray(command.tool_target, float) + limits.step_size * np.array(_MOVES[action])
        target = np.minimum(np.maximum(moved, limits.low), limits.high)
        return replace(command, tool_target=tuple(float(v) for v in target))
    if action in _TURNS:
        turned = command.yaw + limits.yaw_step * _TURNS[action]
        return replace(command, yaw=float(min(max(turned, -limits.yaw_limit), limits.yaw_limit)))
    if action in (OPEN, CLOSE):
        return replace(command, gripper_closed=action == CLOSE)
    if action == STAY:
        return command
    raise ValueError(f"action must be an int in [0, {len(ACTION_NAMES)}), got {action!r}")
