"""The interface between a picking policy and a robot, simulated or real, for a driver author.

Each control period the policy reads a ``RobotStatus`` (its ``vector`` laid out as
``OBS_LAYOUT``), ``apply_action`` turns its action into the next ``CartesianCommand`` and the
robot follows that command for one period. Units: metres, radians, seconds, newtons; frame:
the world frame, whose origin is the arm's base on the table surface, x forward, z up. A
bridge to a real arm implements ``RobotBridge``; the limits it must apply itself, before the
arm's streaming interface, are ``BridgeLimits`` (``safety.SafetyLayer`` applies them to any
bridge). No ROS or vendor dependency here; ``sim_robot.SimulatedRobot`` is the MuJoCo bridge.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from dqnlib._moved import moved_name
from dqnlib.envs.pick.commands import CartesianCommand, CommandLimits


class RobotState(enum.Enum):
    """Where a robot stands: only ``READY`` and ``MOVING`` take commands."""

    IDLE = "idle"  # not reset yet
    READY = "ready"  # reset, at rest, waiting for a command
    MOVING = "moving"  # following the command stream
    STOPPED = "stopped"  # a stop or the watchdog brought the arm to rest; a command resumes
    ESTOPPED = "estopped"  # the emergency stop: only a reset clears it
    FAULT = "fault"  # a fault (named in the error): only a reset clears it


class RobotFaultError(RuntimeError):
    """A robot refused a call because of a fault or an emergency stop (one line: which)."""


@dataclass(frozen=True)
class RobotStatus:
    """What a robot reports once per control period.

    Attributes:
        time: time since the episode's reset (s).
        state: the robot's ``RobotState``.
        joint_positions: arm joint angles J1..J6 (rad).
        joint_velocities: arm joint speeds J1..J6 (rad/s).
        tool_position: the tool point (the centre between the pads) in the world frame (m).
        gripper_opening: distance between the pads (m).
        gripper_force: the gripper motor's force (N; a real gripper reports its current).
        vector: the policy's observation (``OBS_LAYOUT``: the object's part from perception).
        success: the episode's goal is met (the object lifted to the target height).
        fault: the fault's one-line reason ("" when none).
    """

    time: float
    state: RobotState
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    tool_position: np.ndarray
    gripper_opening: float
    gripper_force: float
    vector: np.ndarray
    success: bool
    fault: str = ""


@dataclass(frozen=True)
class BridgeLimits:
    """Limits a bridge applies to each command before it reaches the arm.

    Attributes:
        tool_speed: largest speed of the commanded tool target (m/s).
        tool_acceleration: largest acceleration of the commanded tool target (m/s^2).
        contact_force: largest force the gripper may press on the table or push the object
            into it (N); beyond it the bridge stops the arm with a fault (a protective stop).
        watchdog: longest gap between commands (s); beyond it the arm is brought to rest.
    """

    tool_speed: float = 0.5
    tool_acceleration: float = 10.0
    contact_force: float = 40.0
    watchdog: float = 0.2

    def __post_init__(self) -> None:
        for name in ("tool_speed", "tool_acceleration", "contact_force", "watchdog"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


class RobotBridge(Protocol):
    """What a robot offers a picking policy, once per control period."""

    command_limits: CommandLimits
    control_period: float

    def reset(self, *, seed: int | None = None, start_mode: str | None = None) -> RobotStatus:
        """Bring the arm to an episode's start and clear a stop, e-stop or fault."""
        ...

    def status(self) -> RobotStatus:
        """What the robot reports now."""
        ...

    def command(self) -> CartesianCommand:
        """The command the robot follows now."""
        ...

    def send(self, command: CartesianCommand) -> RobotStatus:
        """Follow ``command`` for one control period (returns when the period is over)."""
        ...

    def hold(self) -> RobotStatus:
        """Run one control period without a new command (the watchdog counts the gap)."""
        ...

    def stop(self) -> RobotStatus:
        """Bring the arm to rest within its limits; the next command resumes."""
        ...

    def estop(self) -> RobotStatus:
        """Stop the arm at once and refuse every command until a reset."""
        ...

    def description(self) -> dict[str, Any]:
        """The cell, as ``description.describe`` gives a ``PickEnv``'s (observation mode and
        layout, actions, control period, arm and gripper, motion limits, task, objects and
        randomisation): what a policy's card is checked against."""
        ...


def __getattr__(name: str) -> Any:
    """``SimulatedRobot``, from ``sim_robot`` where it lives now (its 0.2 import path)."""
    return moved_name(__name__, name)
