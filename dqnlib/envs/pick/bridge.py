"""The thin command interface between a picking policy and a robot, simulated or real.

A policy maps the vector observation (``OBS_LAYOUT``) to an action; ``apply_action`` turns
the action into the next ``CartesianCommand`` (tool target, yaw, gripper); the robot follows
that command for one control period. A bridge to a real arm implements ``RobotBridge``: it
reads the arm's joints and gripper, the object's pose from its perception, and sends the
command to the arm's Cartesian streaming interface. No ROS or vendor dependency here.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from dqnlib.envs.pick.commands import CartesianCommand, CommandLimits
from dqnlib.envs.pick.env import PickEnv


class RobotBridge(Protocol):
    """What a robot offers a picking policy, once per control period."""

    command_limits: CommandLimits
    control_period: float

    def observe(self) -> np.ndarray:
        """The vector observation now (``OBS_LAYOUT``: joints, tool, command, object, pads)."""
        ...

    def command(self) -> CartesianCommand:
        """The command the robot follows now."""
        ...

    def send(self, command: CartesianCommand) -> None:
        """Follow ``command`` for one control period (returns when the period is over)."""
        ...


class SimulatedRobot:
    """``RobotBridge`` on the MuJoCo arm, for trying a policy and a bridge's loop in simulation.

    Args:
        env: the picking env (vector observation) to drive.
    """

    def __init__(self, env: PickEnv) -> None:
        if env.observation_kind != "vector":
            raise ValueError("SimulatedRobot drives a PickEnv with observation='vector'")
        self.env = env
        self.command_limits = env.command_limits
        self.control_period = env.physics.timestep * env.physics.substeps
        self._observation: np.ndarray | None = None
        self.info: dict = {}
        self.done = False

    def reset(self, *, seed: int | None = None, start_mode: str | None = None) -> None:
        """Start an episode (the object placed, the arm at the start mode's pose)."""
        options = {"start_mode": start_mode} if start_mode else None
        self._observation, self.info = self.env.reset(seed=seed, options=options)
        self.done = False

    def observe(self) -> np.ndarray:
        """The vector observation now."""
        if self._observation is None:
            raise RuntimeError("call reset() first")
        return self._observation

    def command(self) -> CartesianCommand:
        """The command the arm follows now."""
        return self.env.command

    def send(self, command: CartesianCommand) -> None:
        """Follow ``command`` for one control period; ``done`` and ``info`` tell the outcome."""
        self._observation, _, terminated, truncated, self.info = self.env.send(command)
        self.done = terminated or truncated
