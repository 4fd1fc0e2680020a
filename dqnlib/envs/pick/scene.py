"""Compose the robot, the object, the table, lights and cameras into one MJCF model."""

from __future__ import annotations

from dataclasses import dataclass

from dqnlib.envs.pick._geometry import look_at_xyaxes
from dqnlib.envs.pick.contacts import contact_pairs_xml
from dqnlib.envs.pick.randomisation import texture_assets_xml
from dqnlib.envs.pick.robot import (
    RobotSpec,
    arm_body_xml,
    robot_actuators_xml,
    robot_coupling_xml,
    robot_defaults_xml,
)

TABLE_GEOM = "table"
MAX_RENDER_SIZE = (480, 640)  # (height, width) of the offscreen buffer


@dataclass(frozen=True)
class PhysicsSpec:
    """Simulation settings; the defaults hold a squeezed box steadily.

    Attributes:
        timestep: physics step (s).
        substeps: physics steps per environment step (20 x 2 ms = 25 Hz control).
        integrator: "implicitfast" (default: cheaper per step than "implicit", which it
            approximates by leaving out the Coriolis derivatives, and as stable with this
            gripper, whose fingers are damped and whose servo has no kv: scripted picks of
            0.1-2 kg boxes and 16k random steps squeezing 0.5-2 kg boxes ran without a
            bad-acceleration warning under both). "Euler" and "RK4" diverge.
        impratio: ratio of frictional to normal constraint impedance (elliptic cones). The
            frictional constraints' softness lets a held object creep down the pads at rest;
            a larger ratio makes them stiffer (the creep figures: ``benchmarks.pick_limits``).
        table_solref, table_solimp: MuJoCo's contact softness of the table, which it imposes
            on every contact it takes part in (it has contact priority; its pair with the
            object has the same, ``contacts``).
    """

    timestep: float = 0.002
    substeps: int = 20
    integrator: str = "implicitfast"
    impratio: float = 100.0
    table_solref: tuple[float, float] = (0.005, 1.0)
    table_solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)

    def __post_init__(self) -> None:
        if not self.timestep > 0:
            raise ValueError(f"timestep must be > 0, got {self.timestep}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps}")
        if self.integrator not in ("implicit", "implicitfast", "Euler", "RK4"):
            raise ValueError(
                f"integrator must be implicit|implicitfast|Euler|RK4, got {self.integrator}"
            )


# Frames the whole arm from its base to its raised elbow, and the workspace in front of it.
SCENE_CAMERA_POS = (0.95, -0.55, 0.55)
SCENE_CAMERA_TARGET = (0.33, 0.0, 0.30)
# Fixed beside the table, in front of the arm and to its right, looking down at the spawn
# area at about 20 degrees: every spawn place and the gripper's lift stay in view, and the
# fingers never hide the object from it (``benchmarks.pick_camera`` measures both).
CELL_CAMERA_POS = (0.85, -0.40, 0.22)
CELL_CAMERA_TARGET = (0.43, 0.0, 0.04)
CELL_CAMERA_FOVY = 33


def scene_xml(
    robot: RobotSpec, physics: PhysicsSpec, object_body_xml: str, object_assets_xml: str = ""
) -> str:
    """Return the complete MJCF document."""
    tendon, equality = robot_coupling_xml()
    pairs = contact_pairs_xml(robot, TABLE_GEOM, physics.table_solref, physics.table_solimp)
    scene_axes = look_at_xyaxes(SCENE_CAMERA_POS, SCENE_CAMERA_TARGET)
    cell_axes = look_at_xyaxes(CELL_CAMERA_POS, CELL_CAMERA_TARGET)
    return f"""
<mujoco model="dqnlib_pick">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{physics.timestep}" integrator="{physics.integrator}" cone="elliptic"
          impratio="{physics.impratio}"/>
  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="{MAX_RENDER_SIZE[1]}" offheight="{MAX_RENDER_SIZE[0]}"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.5 0.5 0.5"/>
  </visual>
  <default>{robot_defaults_xml()}</default>
  <asset>{texture_assets_xml()}{object_assets_xml}</asset>
  <worldbody>
    <light pos="0.4 -0.3 1.5" dir="0 0.2 -1" castshadow="false" diffuse="0.6 0.6 0.6"/>
    <geom name="{TABLE_GEOM}" type="plane" size="3 3 0.05" rgba="0.22 0.24 0.27 1"
          contype="1" conaffinity="2" priority="2"
          solref="{" ".join(map(str, physics.table_solref))}"
          solimp="{" ".join(map(str, physics.table_solimp))}"/>
    <camera name="scene" pos="{" ".join(map(str, SCENE_CAMERA_POS))}" xyaxes="{scene_axes}"
            fovy="55"/>
    <camera name="cell" pos="{" ".join(map(str, CELL_CAMERA_POS))}" xyaxes="{cell_axes}"
            fovy="{CELL_CAMERA_FOVY}"/>
    {arm_body_xml(robot)}
    {object_body_xml}
  </worldbody>
  <contact>{pairs}</contact>
  <tendon>{tendon}</tendon>
  <equality>{equality}</equality>
  <actuator>{robot_actuators_xml(robot)}</actuator>
</mujoco>
"""
