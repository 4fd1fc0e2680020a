"""``RobotBridge`` on the MuJoCo arm: a policy's loop, a bridge's limits, stops and faults
tried in simulation, optionally paced to the control period in real time.

Faults can be injected at each stage (``FAULT_STAGES``) to try a driver's handling of them:
the call at that stage raises ``RobotFaultError`` (one line) and the robot stays in
``RobotState.FAULT`` until a reset. The simulation itself raises one too, on a MuJoCo
warning (an unstable step) or on a protective stop (the gripper pressing on the table past
``BridgeLimits.contact_force``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from dqnlib.envs.pick.bridge import BridgeLimits, RobotFaultError, RobotState, RobotStatus
from dqnlib.envs.pick.commands import CartesianCommand
from dqnlib.envs.pick.description import describe
from dqnlib.envs.pick.env import PickEnv
from dqnlib.envs.pick.motion import ToolPath
from dqnlib.envs.pick.observation import OBS_LAYOUT
from dqnlib.envs.pick.pacing import Pacer
from dqnlib.envs.pick.robot import GRIPPER_ACTUATOR

FAULT_STAGES = ("reset", "status", "send", "hold", "stop")
_TAKES_COMMANDS = (RobotState.READY, RobotState.MOVING, RobotState.STOPPED)


class SimulatedRobot:
    """The simulated arm behind the ``RobotBridge`` interface.

    Args:
        env: the picking env (vector observation) to drive.
        limits: the bridge's limits (defaults when None).
        real_time: pace each period to ``control_period`` by the wall clock (``jitter``
            reports how well); the env itself never waits.
        faults: a one-line reason per stage of ``FAULT_STAGES`` to fail at, each once.

    Raises:
        ValueError: the env's observation is not the vector, or a stage is unknown.
    """

    def __init__(
        self,
        env: PickEnv,
        limits: BridgeLimits | None = None,
        *,
        real_time: bool = False,
        faults: dict[str, str] | None = None,
    ) -> None:
        if env.observation_kind != "vector":
            raise ValueError("SimulatedRobot drives a PickEnv with observation='vector'")
        unknown = set(faults or {}) - set(FAULT_STAGES)
        if unknown:
            raise ValueError(f"faults has unknown stages {sorted(unknown)}; use {FAULT_STAGES}")
        self.env = env
        self.limits = limits or BridgeLimits()
        self.command_limits = env.command_limits
        self.control_period = env.physics.timestep * env.physics.substeps
        self.state = RobotState.IDLE
        self.info: dict = {}
        self.done = False
        self._faults = dict(faults or {})
        self._fault = ""
        self._pacer = Pacer(self.control_period) if real_time else None
        self._stream = ToolPath(
            self.control_period, self.limits.tool_speed, self.limits.tool_acceleration
        )
        self._observation: np.ndarray | None = None
        self._since_command = 0.0
        self._time = 0.0
        self._grip = env.model.actuator(GRIPPER_ACTUATOR).id

    # --- the RobotBridge interface ---------------------------------------------------------
    def reset(self, *, seed: int | None = None, start_mode: str | None = None) -> RobotStatus:
        """Start an episode (the object placed, the arm at rest at the start mode's pose) and
        clear any stop, e-stop or fault."""
        self._inject("reset")
        options = {"start_mode": start_mode} if start_mode else None
        self._observation, self.info = self.env.reset(seed=seed, options=options)
        self.state, self._fault, self.done = RobotState.READY, "", False
        self._stream.reset(np.array(self.env.command.tool_target))
        self._since_command = self._time = 0.0
        if self._pacer is not None:
            self._pacer.start()
        return self._status()

    def status(self) -> RobotStatus:
        """What the robot reports now (``RobotStatus``: units and frames there)."""
        self._inject("status")
        return self._status()

    def _status(self) -> RobotStatus:
        if self._observation is None:
            raise RuntimeError("call reset() first")
        d, controller = self.env.data, self.env.controller
        return RobotStatus(
            time=self._time,
            state=self.state,
            joint_positions=controller.joint_positions(d).copy(),
            joint_velocities=controller.joint_velocities(d).copy(),
            tool_position=controller.tool_position(d).copy(),
            gripper_opening=float(self._observation[OBS_LAYOUT["opening"]][0]),
            gripper_force=abs(float(d.actuator_force[self._grip])),
            vector=self._observation,
            success=bool(self.info.get("is_success", False)),
            fault=self._fault,
        )

    def observe(self) -> np.ndarray:
        """The policy's vector observation now (``status().vector``)."""
        return self.status().vector

    def command(self) -> CartesianCommand:
        """The command the arm follows now."""
        return self.env.command

    def send(self, command: CartesianCommand) -> RobotStatus:
        """Follow ``command`` for one control period, its target moved within the bridge's
        speed and acceleration limits; ``done`` and ``info`` tell the episode's outcome.

        Raises:
            RobotFaultError: the robot is e-stopped or in a fault, or one happened now.
            CommandRefusedError: the env's command layer refused the command.
        """
        self._require(_TAKES_COMMANDS, "send")
        self._inject("send")
        self._since_command = 0.0
        self.state = RobotState.MOVING
        target = self._stream.advance(np.asarray(command.tool_target, float))
        return self._period(replace(command, tool_target=tuple(float(v) for v in target)))

    def hold(self) -> RobotStatus:
        """Run one control period on the last command (no new one came); past the watchdog's
        gap the arm is brought to rest as by ``stop``."""
        self._require((*_TAKES_COMMANDS, RobotState.ESTOPPED), "hold")
        self._inject("hold")
        self._since_command += self.control_period
        if self.state is RobotState.MOVING and self._since_command > self.limits.watchdog:
            return self._stop()
        target = self._stream.advance(np.asarray(self.env.command.tool_target, float))
        held = replace(self.env.command, tool_target=tuple(float(v) for v in target))
        return self._period(held)

    def stop(self) -> RobotStatus:
        """Bring the arm to rest within the acceleration limit (one period; ``hold`` runs
        the rest); the next ``send`` resumes."""
        self._require(_TAKES_COMMANDS, "stop")
        self._inject("stop")
        return self._stop()

    def estop(self) -> RobotStatus:
        """Stop the arm at once where it is; every command is refused until a reset."""
        self._require((*_TAKES_COMMANDS, RobotState.ESTOPPED, RobotState.FAULT), "estop")
        self.env.halt()
        self._stream.reset(np.array(self.env.command.tool_target))
        self.state = RobotState.ESTOPPED
        return self._period(self.env.command)

    def description(self) -> dict[str, Any]:
        """The simulated cell: ``description.describe`` of its ``PickEnv``."""
        return describe(self.env)

    def jitter(self) -> dict[str, float]:
        """How well real-time periods kept to ``control_period`` (``Pacer.jitter``).

        Raises:
            RuntimeError: the robot is not paced in real time.
        """
        if self._pacer is None:
            raise RuntimeError("jitter is measured only with real_time=True")
        return self._pacer.jitter()

    # --- one period, faults ----------------------------------------------------------------
    def _stop(self) -> RobotStatus:
        self.state = RobotState.STOPPED
        rest = self._stream.stopping_point()
        self._stream.reset(self._stream.point)  # the stream's target jumps to its rest point
        command = replace(self.env.command, tool_target=tuple(float(v) for v in rest))
        return self._period(command)

    def _period(self, command: CartesianCommand) -> RobotStatus:
        self._observation, _, terminated, truncated, self.info = self.env.send(command)
        self._time += self.control_period
        self.done = terminated or truncated
        if self._pacer is not None:
            self._pacer.wait()
        state = self.env.last_state
        pressing = max(state.floor_force, state.object_press_force)
        if any(int(w.number) for w in self.env.data.warning):
            self._fail("physics: MuJoCo warned of an unstable step")
        if pressing > self.limits.contact_force:
            self._fail(
                f"protective stop: the gripper pressed {pressing:.0f} N on the table "
                f"(limit {self.limits.contact_force:g} N)"
            )
        return self._status()

    def _fail(self, reason: str) -> None:
        self.env.halt()
        self.state, self._fault = RobotState.FAULT, reason
        raise RobotFaultError(reason)

    def _inject(self, stage: str) -> None:
        reason = self._faults.pop(stage, None)
        if reason is not None:
            if self._observation is not None:
                self.env.halt()
            self.state, self._fault = RobotState.FAULT, f"{stage}: {reason}"
            raise RobotFaultError(self._fault)

    def _require(self, states: tuple[RobotState, ...], call: str) -> None:
        if self.state not in states:
            why = f" ({self._fault})" if self._fault else ""
            raise RobotFaultError(f"{call} refused: the robot is {self.state.value}{why}")
