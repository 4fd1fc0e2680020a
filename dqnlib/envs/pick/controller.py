"""The robot's controller: Cartesian tool-point targets -> joint targets for the position servos.

Damped-least-squares inverse kinematics on a private copy of the kinematic state, warm-started
from the previous joint target, holding the tool pointing straight down with the fingers closing
along the world y axis. Gravity is compensated in the model (``gravcomp``), so the servos track.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dqnlib.envs.pick._deps import mujoco
from dqnlib.envs.pick.robot import ARM_JOINTS, GRIPPER_ACTUATOR, TOOL_SITE, RobotSpec

# Tool frame pointing down: the flange's z axis along -world z, the fingers' y along world y.
TOOL_DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
# An elbow-up seed with the tool pointing down, in front of the robot.
IK_SEED = np.array([0.0, 0.4, 1.7, 0.0, 1.04, 0.0])


class ArmController:
    """Turns tool-point targets into joint targets and sets the servo controls.

    Args:
        model: the compiled scene (from ``scene_xml``).
        spec: the robot's spec (for the gripper opening).
        damping: DLS damping (m); larger is steadier near singularities, slower to converge.
        iterations: IK iterations per ``set_target`` call. Warm-started from the previous
            solution with the target moving ~1 cm per call, one iteration tracks to < 1 mm.
    """

    def __init__(
        self, model, spec: RobotSpec, *, damping: float = 0.02, iterations: int = 1
    ) -> None:
        if not damping > 0:
            raise ValueError(f"damping must be > 0, got {damping}")
        if iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        self.model = model
        self.spec = spec
        self.damping = damping
        self.iterations = iterations
        self._scratch = mujoco.MjData(model)
        joints = [model.joint(name) for name in ARM_JOINTS]
        self._qadr = np.array([int(j.qposadr[0]) for j in joints])
        self._vadr = np.array([int(j.dofadr[0]) for j in joints])
        self._low = np.array([j.range[0] for j in joints])
        self._high = np.array([j.range[1] for j in joints])
        self._arm_act = np.array([model.actuator(name).id for name in ARM_JOINTS])
        self._grip_act = model.actuator(GRIPPER_ACTUATOR).id
        self._site = model.site(TOOL_SITE).id
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._jac = np.zeros((6, 6))
        self._err = np.zeros(6)
        self._damp_eye = damping**2 * np.eye(6)
        self._last_target = np.full(3, np.nan)
        self.joint_target = IK_SEED.copy()
        self.residual = np.inf

    def solve(
        self, tool_target: Sequence[float], q_start: np.ndarray, iterations: int
    ) -> np.ndarray:
        """Return joint angles placing the tool point at ``tool_target``, pointing down."""
        d, jac, err = self._scratch, self._jac, self._err
        q = np.minimum(np.maximum(np.asarray(q_start, float), self._low), self._high)
        target = np.asarray(tool_target, float)
        for _ in range(iterations):
            d.qpos[self._qadr] = q
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)
            rot = d.site_xmat[self._site].reshape(3, 3)
            e = TOOL_DOWN @ rot.T  # rotation from the current to the wanted frame
            err[:3] = target - d.site_xpos[self._site]
            err[3:] = (e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1])
            err[3:] *= 0.5
            mujoco.mj_jacSite(self.model, d, self._jacp, self._jacr, self._site)
            jac[:3] = self._jacp[:, self._vadr]
            jac[3:] = self._jacr[:, self._vadr]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + self._damp_eye, err)
            q = np.minimum(np.maximum(q + dq, self._low), self._high)
        self.residual = float(np.abs(err).max())
        return q

    def set_target(self, data, tool_target: Sequence[float]) -> None:
        """Update the arm's servo targets so the tool point moves to ``tool_target``.

        The IK is skipped when the target is unchanged and the last solution had converged.
        """
        target = np.asarray(tool_target, float)
        if self.residual > 1e-5 or not np.array_equal(target, self._last_target):
            self.joint_target = self.solve(target, self.joint_target, self.iterations)
            self._last_target = target.copy()
        data.ctrl[self._arm_act] = self.joint_target

    def set_gripper(self, data, closed: bool) -> None:
        """Command the gripper fully closed or fully open (the servo's force limit squeezes)."""
        data.ctrl[self._grip_act] = 0.0 if closed else self.spec.max_opening

    def reset(self, data, tool_target: Sequence[float], *, iterations: int = 60) -> None:
        """Put the arm at rest with the tool point at ``tool_target`` (solved from the seed)."""
        self.joint_target = self.solve(tool_target, IK_SEED, iterations)
        self._last_target = np.asarray(tool_target, float).copy()
        data.qpos[self._qadr] = self.joint_target
        data.qvel[self._vadr] = 0.0
        data.ctrl[self._arm_act] = self.joint_target

    def joint_positions(self, data) -> np.ndarray:
        """Arm joint angles (rad)."""
        return data.qpos[self._qadr]

    def joint_velocities(self, data) -> np.ndarray:
        """Arm joint velocities (rad/s)."""
        return data.qvel[self._vadr]

    def tool_position(self, data) -> np.ndarray:
        """Tool point (centre between the pads) in the world frame."""
        return data.site_xpos[self._site]

    def tool_rotation(self, data) -> np.ndarray:
        """Tool frame as a 3x3 rotation matrix (columns are the frame's axes in world)."""
        return data.site_xmat[self._site].reshape(3, 3)
