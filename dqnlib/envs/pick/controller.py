"""The robot's controller: Cartesian tool-point targets -> joint speeds for the arm's servos.

Damped-least-squares inverse kinematics on a private copy of the kinematic state, warm-started
from the previous joint target, holding the tool pointing straight down with the fingers closing
along the world y axis. Each control period the servos' references move in a straight line
from where they are to the new joint target, at no more than each joint's speed limit (a
reference further away than one period at full speed gets there over several periods).
Gravity is compensated through the servos, so they track.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dqnlib.envs.pick._deps import mujoco
from dqnlib.envs.pick.robot import (
    ARM_JOINTS,
    DAMPER_SUFFIX,
    GRIPPER_ACTUATOR,
    TOOL_SITE,
    RobotSpec,
)

# Tool frame pointing down: the flange's z axis along -world z, the fingers' y along world y.
TOOL_DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
# An elbow-up seed with the tool pointing down, in front of the robot.
IK_SEED = np.array([0.0, 0.4, 1.7, 0.0, 1.04, 0.0])


class ArmController:
    """Turns tool-point targets into joint targets and sets the servo controls.

    Args:
        model: the compiled scene (from ``scene_xml``).
        spec: the robot's spec (for the gripper opening and the joint speed limits).
        period: the control period (s): physics timestep times substeps per env step.
        damping: DLS damping (m); larger is steadier near singularities, slower to converge.
        iterations: most IK iterations per ``set_target`` call; it stops once the pose error
            is below ``tolerance``. Warm-started from the previous solution, a 1 cm move takes
            one or two; a single iteration per 3 cm move let the tool tilt by 8 degrees.
        tolerance: pose error (m, and rad for the orientation) at which the IK stops.
    """

    def __init__(
        self,
        model,
        spec: RobotSpec,
        *,
        period: float,
        damping: float = 0.02,
        iterations: int = 8,
        tolerance: float = 1e-4,
    ) -> None:
        if not period > 0:
            raise ValueError(f"period must be > 0, got {period}")
        if not damping > 0:
            raise ValueError(f"damping must be > 0, got {damping}")
        if iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        self.model = model
        self.spec = spec
        self.damping = damping
        self.iterations = iterations
        self.tolerance = tolerance
        self.period = period
        self._scratch = mujoco.MjData(model)
        joints = [model.joint(name) for name in ARM_JOINTS]
        self._qadr = np.array([int(j.qposadr[0]) for j in joints])
        self._vadr = np.array([int(j.dofadr[0]) for j in joints])
        self._low = np.array([j.range[0] for j in joints])
        self._high = np.array([j.range[1] for j in joints])
        self._arm_act = np.array([model.actuator(name).id for name in ARM_JOINTS])
        self._damper_act = np.array(
            [model.actuator(name + DAMPER_SUFFIX).id for name in ARM_JOINTS]
        )
        self._act_adr = np.array([int(model.actuator_actadr[a]) for a in self._arm_act])
        self._speed = np.radians(np.asarray(spec.joint_speed_limits, float))
        self._speed *= spec.reference_speed_share
        self._command = np.zeros(len(ARM_JOINTS))
        self._grip_act = model.actuator(GRIPPER_ACTUATOR).id
        self._grip_act_adr = int(model.actuator_actadr[self._grip_act])
        self._site = model.site(TOOL_SITE).id
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._jac = np.zeros((6, 6))
        self._err = np.zeros(6)
        self._damp_eye = damping**2 * np.eye(6)
        self._last_target = np.full(4, np.nan)  # the tool point and yaw last solved for
        self.joint_target = IK_SEED.copy()
        self.residual = np.inf

    def solve(
        self,
        tool_target: Sequence[float],
        q_start: np.ndarray,
        iterations: int,
        yaw: float = 0.0,
    ) -> np.ndarray:
        """Return joint angles placing the tool point at ``tool_target``, pointing down, turned
        by ``yaw`` (rad) about the world z axis (at 0 the fingers close along world y).

        ``residual`` is left at the pose error of the last pose evaluated (the returned one
        when the IK converged within ``iterations``, the one before the last step otherwise).
        """
        d, jac, err = self._scratch, self._jac, self._err
        q = np.minimum(np.maximum(np.asarray(q_start, float), self._low), self._high)
        target = np.asarray(tool_target, float)
        c, s_ = np.cos(yaw), np.sin(yaw)
        wanted = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ TOOL_DOWN
        for _ in range(iterations):
            d.qpos[self._qadr] = q
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)
            rot = d.site_xmat[self._site].reshape(3, 3)
            e = wanted @ rot.T  # rotation from the current to the wanted frame
            err[:3] = target - d.site_xpos[self._site]
            err[3:] = (e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1])
            err[3:] *= 0.5
            self.residual = float(np.abs(err).max())
            if self.residual < self.tolerance:
                break
            mujoco.mj_jacSite(self.model, d, self._jacp, self._jacr, self._site)
            jac[:3] = self._jacp[:, self._vadr]
            jac[3:] = self._jacr[:, self._vadr]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + self._damp_eye, err)
            q = np.minimum(np.maximum(q + dq, self._low), self._high)
        return q

    def set_target(self, data, tool_target: Sequence[float], yaw: float = 0.0) -> None:
        """Set the arm's servo speeds so that the tool point moves to ``tool_target``, the
        tool turned by ``yaw``.

        The servos' references head for the new joint target so as to reach it at the end of
        this control period, at speeds scaled down together where a joint would pass its
        speed limit (so the joints stay coordinated and the tool keeps to its path; the
        target is then reached over more periods). Call ``advance`` to run the period.
        The IK is skipped when the target is unchanged and the last solution had converged.
        """
        target = np.append(np.asarray(tool_target, float), yaw)
        if self.residual >= self.tolerance or not np.array_equal(target, self._last_target):
            self.joint_target = self.solve(target[:3], self.joint_target, self.iterations, yaw)
            self._last_target = target
        error = self.joint_target - data.act[self._act_adr]
        wanted = error / self.period
        scale = min(1.0, float(np.min(self._speed / (np.abs(wanted) + 1e-12))))
        self._command = scale * wanted

    def advance(self, model, data, substeps: int) -> None:
        """Run ``substeps`` physics steps: the references move at the speeds ``set_target``
        chose, while the velocity servos' target speeds follow them through a first-order
        filter (``RobotSpec.damper_filter``: a step in their target speed jerks the arm)."""
        data.ctrl[self._arm_act] = self._command
        data.ctrl[self._damper_act] = self._command
        mujoco.mj_step(model, data, nstep=substeps)

    def set_gripper(self, data, closed: bool) -> None:
        """Move the gripper towards fully closed or fully open at its finger speed (the servo's
        force limit squeezes)."""
        rate = 2.0 * self.spec.grip_reference_speed
        data.ctrl[self._grip_act] = -rate if closed else rate

    def gripper_force(self, data) -> float:
        """The gripper servo's force (N; negative squeezing), what its motor current measures."""
        return float(data.actuator_force[self._grip_act])

    def reset(
        self, data, tool_target: Sequence[float], yaw: float = 0.0, *, iterations: int = 60
    ) -> None:
        """Put the arm at rest with the tool point at ``tool_target`` (solved from the seed) and
        the gripper's reference fully open."""
        seed = IK_SEED.copy()
        seed[5] -= yaw  # joint 6 turns the tool (its axis points down)
        self.joint_target = self.solve(tool_target, seed, iterations, yaw)
        self._last_target = np.append(np.asarray(tool_target, float), yaw)
        data.qpos[self._qadr] = self.joint_target
        data.qvel[self._vadr] = 0.0
        data.act[self._act_adr] = self.joint_target
        self._command = np.zeros(len(ARM_JOINTS))
        data.ctrl[self._arm_act] = 0.0
        data.ctrl[self._damper_act] = 0.0
        data.act[self._grip_act_adr] = self.spec.max_opening  # the fingers start open

    def joint_positions(self, data) -> np.ndarray:
        """Arm joint angles (rad)."""
        return data.qpos[self._qadr]

    def joint_references(self, data) -> np.ndarray:
        """Where the arm's servos are taking the joints now (rad)."""
        return data.act[self._act_adr]

    def joint_velocities(self, data) -> np.ndarray:
        """Arm joint velocities (rad/s)."""
        return data.qvel[self._vadr]

    def tool_position(self, data) -> np.ndarray:
        """Tool point (centre between the pads) in the world frame."""
        return data.site_xpos[self._site]

    def tool_rotation(self, data) -> np.ndarray:
        """Tool frame as a 3x3 rotation matrix (columns are the frame's axes in world)."""
        return data.site_xmat[self._site].reshape(3, 3)
