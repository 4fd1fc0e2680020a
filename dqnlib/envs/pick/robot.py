"""The robot part: a six-joint arm with VS060-like proportions and a Hand-E-like gripper, in MJCF.

Only primitive geoms. The arm stands at the world origin on the table (z = 0). In the zero pose
every link points up; joints 2, 3 and 5 pitch about y, joints 1, 4 and 6 roll about the link axis.
Each arm joint is driven by an integrated-velocity servo: the controller commands a joint speed
(at most the joint's speed limit) that MuJoCo integrates into the servo's reference, so the
reference moves in a straight line through each control period instead of jumping; the
joint's torque (gravity compensation included) is capped at its torque limit.
The gripper's two slide fingers are coupled by a joint equality and driven together through a
fixed tendon (the sum of the two finger strokes, i.e. the opening between the pads) by one
force-limited position servo, so closing on an object always squeezes it with a bounded force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dqnlib.envs.pick._geometry import look_at_xyaxes

ARM_JOINTS = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
FINGER_JOINTS = ("finger_left", "finger_right")
PAD_GEOMS = ("pad_left", "pad_right")
TOOL_SITE = "tool"
GRIPPER_ACTUATOR = "gripper"
DAMPER_SUFFIX = "_damper"  # the velocity servo beside each arm joint's position servo


@dataclass(frozen=True)
class RobotSpec:
    """Dimensions (m), limits and servo gains of the arm and gripper.

    Attributes:
        base_height: floor to the shoulder joint (VS060: 345 mm).
        upper_arm: shoulder to elbow (305 mm).
        forearm: elbow to the wrist pitch joint (300 mm).
        wrist: wrist pitch joint to the flange (70 mm).
        finger_stroke: travel of each finger; the opening between the pads is twice this.
        pad_friction: sliding friction of the finger pads; their contact with the object has
            the product of the pad's and the object's (``contacts``).
        pad_solref, pad_solimp: MuJoCo's contact softness of the pads (``solref`` time
            constant and damping ratio, ``solimp`` dmin, dmax, width), which their pairs with
            the object have.
        grip_force: force limit of the gripper servo (N, on each finger).
        grip_speed: speed limit of each finger (m/s; Hand-E: 20-150 mm/s): the gripper
            servo's reference moves at ``grip_reference_share`` of it until fully open or
            closed, and the servo squeezes with up to ``grip_force`` once the pads meet the
            object.
        grip_reference_share: the share of ``grip_speed`` the gripper servo's reference moves
            at. The fingers overshoot their reference's speed by about a quarter as they start
            (at the default 1 they peak at 191 mm/s against 150): at 0.77 the peak stays within
            ``grip_speed`` (``tests/envs/test_pick_physics.py``). The default stays 1 while the
            shipped policy is the one trained with it: at 0.77 it fell from 50/50 per start mode
            to 49/50 far and 41/50 above (``benchmarks.pick_card``).
        finger_damping: viscous damping of each finger (N s/m). Kept light: a damping that
            slowed the fingers to a safe closing speed (250) made the squeezing pads oscillate
            by 2.8 mm at 3 Hz under the 2 ms timestep.
        arm_kp, arm_kv: position and velocity gains of the strongest joint's servos; the
            others' scale with their torque limits.
        joint_speed_limits: largest speed of each arm joint (deg/s), J1..J6.
        reference_speed_share: the share of each joint's speed limit its servo's reference
            moves at, at most: a joint catching up with its reference overshoots the
            reference's speed, and the margin keeps the actual speed within the limit.
        joint_torque_limits: largest torque of each arm joint (N m), J1..J6, gravity
            compensation included.
        gravity_compensation: the joint servos cancel the weight of the arm and gripper (not of
            a held object), within the torque limits.
        damper_filter: time constant (s) of the first-order filter through which each velocity
            servo's target speed follows the commanded one (MuJoCo's ``filterexact``
            dynamics): a step in the target speed jerked the tool at each start and stop.

    The speed limits are the VS060's as DENSO's own published robot description for the
    VS060 gives them (J1..J6: 225, 150, 164, 225, 173 and 360 deg/s: the joint ``velocity``
    limits of ``vs060_description/vs060.urdf`` in DENSO's ``denso_robot_ros``, rounded to the
    degree); the servos' references keep to ``reference_speed_share`` of them, and the joints'
    actual speeds stay within them (tests/envs/test_pick_limits.py checks scripted picks at
    every step size). The torque limits are not a data sheet's: each
    holds the arm at full reach with a 2 kg object with at least twice the torque to spare.
    """

    base_height: float = 0.345
    upper_arm: float = 0.305
    forearm: float = 0.300
    wrist: float = 0.070
    finger_stroke: float = 0.025
    pad_friction: float = 1.5
    pad_solref: tuple[float, float] = (0.01, 1.0)
    pad_solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    grip_force: float = 40.0
    grip_speed: float = 0.15
    finger_damping: float = 20.0
    arm_kp: float = 3000.0
    arm_kv: float = 120.0
    joint_speed_limits: tuple[float, ...] = (225.0, 150.0, 164.0, 225.0, 173.0, 360.0)
    reference_speed_share: float = 0.9
    grip_reference_share: float = 1.0
    joint_torque_limits: tuple[float, ...] = (80.0, 120.0, 60.0, 15.0, 15.0, 8.0)
    gravity_compensation: bool = True
    damper_filter: float = 0.02

    @property
    def grip_reference_speed(self) -> float:
        """The speed of each finger's reference (m/s)."""
        return self.grip_speed * self.grip_reference_share

    def __post_init__(self) -> None:
        for name in ("grip_force", "grip_speed", "finger_stroke", "arm_kp", "damper_filter"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("reference_speed_share", "grip_reference_share"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {getattr(self, name)}")
        for name in ("joint_speed_limits", "joint_torque_limits"):
            limits = getattr(self, name)
            if len(limits) != len(ARM_JOINTS) or not all(value > 0 for value in limits):
                raise ValueError(f"{name} must be {len(ARM_JOINTS)} values > 0, got {limits}")

    @property
    def max_opening(self) -> float:
        """Largest distance between the two pads (m)."""
        return 2.0 * self.finger_stroke

    @property
    def tool_offset(self) -> float:
        """Distance from the flange to the tool point (the centre between the pads)."""
        return _PALM_BOTTOM + _PAD_CENTRE

    @property
    def fingertip_offset(self) -> float:
        """How far the fingertips (the pads' and fingers' lower ends) hang below the tool point.

        The tool point is the centre between the pads, so the lowest part of the gripper is
        12 mm below it: a tool point lower than this above the table presses the fingers into it.
        """
        return max(_PAD_HALF[2], 2.0 * _FINGER_HALF[2] - _PAD_CENTRE)


# Gripper layout along the flange axis (m from the flange).
_PALM_BOTTOM = 0.09
_PAD_CENTRE = 0.038
_PAD_HALF = (0.011, 0.002, 0.012)
_FINGER_HALF = (0.011, 0.004, 0.025)

# Beside the palm and below its bottom face (the palm filled the top third of the image from
# higher up), looking down past the fingertips: the fingers frame the image's sides.
_WRIST_CAMERA = (-0.07, 0.0, 0.095)
_WRIST_TARGET = (0.0, 0.0, 0.2)

# Collision bits: robot geoms collide with the world and the object, never with each other.
ROBOT_COLLISION = 'contype="2" conaffinity="1"'


def _softness(solref: tuple[float, ...], solimp: tuple[float, ...]) -> str:
    return f'solref="{" ".join(map(str, solref))}" solimp="{" ".join(map(str, solimp))}"'


def _joint_limits(spec: RobotSpec, index: int) -> str:
    torque = spec.joint_torque_limits[index]
    gravity = ' actuatorgravcomp="true"' if spec.gravity_compensation else ""
    return f' actuatorfrcrange="{-torque:g} {torque:g}"{gravity}'


def arm_body_xml(spec: RobotSpec) -> str:
    """Return the MJCF ``<body>`` tree of the arm with the gripper (for ``<worldbody>``)."""
    grav = ' gravcomp="1"' if spec.gravity_compensation else ""
    half_fore = spec.forearm / 2.0
    return f"""
<geom name="base" type="cylinder" size="0.08 0.05" pos="0 0 0.05" rgba="0.3 0.3 0.35 1"
      {ROBOT_COLLISION}/>
<body name="link1" pos="0 0 0.1" childclass="robot"{grav}>
  <joint name="joint1" axis="0 0 1" range="-170 170"{_joint_limits(spec, 0)}/>
  <inertial pos="0 0 0.1" mass="3" diaginertia="0.03 0.03 0.02"/>
  <geom type="cylinder" size="0.07 {(spec.base_height - 0.1) / 2:.4f}"
        pos="0 0 {(spec.base_height - 0.1) / 2:.4f}"/>
  <body name="link2" pos="0 0 {spec.base_height - 0.1:.4f}"{grav}>
    <joint name="joint2" axis="0 1 0" range="-120 120"{_joint_limits(spec, 1)}/>
    <inertial pos="0 0 {spec.upper_arm / 2:.4f}" mass="3" diaginertia="0.03 0.03 0.005"/>
    <geom type="capsule" fromto="0 0 0 0 0 {spec.upper_arm:.4f}" size="0.05"/>
    <body name="link3" pos="0 0 {spec.upper_arm:.4f}"{grav}>
      <joint name="joint3" axis="0 1 0" range="-20 160"{_joint_limits(spec, 2)}/>
      <inertial pos="0 0 0.07" mass="2" diaginertia="0.01 0.01 0.003"/>
      <geom type="capsule" fromto="0 0 0 0 0 {half_fore:.4f}" size="0.045"/>
      <body name="link4" pos="0 0 {half_fore:.4f}"{grav}>
        <joint name="joint4" axis="0 0 1" range="-270 270"{_joint_limits(spec, 3)}/>
        <inertial pos="0 0 0.07" mass="1.5" diaginertia="0.006 0.006 0.002"/>
        <geom type="capsule" fromto="0 0 0 0 0 {half_fore:.4f}" size="0.035"/>
        <body name="link5" pos="0 0 {half_fore:.4f}"{grav}>
          <joint name="joint5" axis="0 1 0" range="-120 120"{_joint_limits(spec, 4)}/>
          <inertial pos="0 0 0.03" mass="0.8" diaginertia="0.001 0.001 0.001"/>
          <geom type="cylinder" size="0.035 {spec.wrist / 2:.4f}" pos="0 0 {spec.wrist / 2:.4f}"
               />
          <body name="link6" pos="0 0 {spec.wrist:.4f}"{grav}>
            <joint name="joint6" axis="0 0 1" range="-360 360"{_joint_limits(spec, 5)}/>
            {_gripper_xml(spec)}
          </body>
        </body>
      </body>
    </body>
  </body>
</body>
"""


def _gripper_xml(spec: RobotSpec) -> str:
    pad_z = _PALM_BOTTOM + _PAD_CENTRE
    finger_z = _PALM_BOTTOM + _FINGER_HALF[2]
    fingers = []
    softness = _softness(spec.pad_solref, spec.pad_solimp)
    for name, sign in (("left", 1.0), ("right", -1.0)):
        fingers.append(f"""
<body name="finger_{name}" pos="0 0 0">
  <joint name="finger_{name}" type="slide" axis="0 {sign:g} 0" range="0 {spec.finger_stroke}"
         damping="{spec.finger_damping}" armature="0.01"/>
  <inertial pos="0 {sign * 0.008:.4f} {finger_z:.4f}" mass="0.05"
            diaginertia="1e-5 1e-5 1e-5"/>
  <geom name="finger_{name}" type="box" size="{_FINGER_HALF[0]} {_FINGER_HALF[1]} {_FINGER_HALF[2]}"
        pos="0 {sign * (2 * _PAD_HALF[1] + _FINGER_HALF[1]):.4f} {finger_z:.4f}"/>
  <geom name="pad_{name}" type="box" size="{_PAD_HALF[0]} {_PAD_HALF[1]} {_PAD_HALF[2]}"
        pos="0 {sign * _PAD_HALF[1]:.4f} {pad_z:.4f}" condim="4" priority="1" {softness}
        friction="{spec.pad_friction} 0.01 0.0001" rgba="0.15 0.15 0.15 1" {ROBOT_COLLISION}/>
</body>""")
    return f"""
<inertial pos="0 0 0.05" mass="0.9" diaginertia="0.001 0.001 0.001"/>
<geom name="coupling" type="cylinder" size="0.035 0.005" pos="0 0 0.005"/>
<geom name="palm" type="box" size="0.03 0.045 0.04" pos="0 0 0.05" class="gripper"/>
<site name="{TOOL_SITE}" pos="0 0 {pad_z:.4f}" size="0.004" rgba="1 0 0 0.6" group="4"/>
<camera name="wrist" pos="{" ".join(map(str, _WRIST_CAMERA))}"
        xyaxes="{look_at_xyaxes(_WRIST_CAMERA, _WRIST_TARGET, up=(1.0, 0.0, 0.0))}" fovy="75"/>
{"".join(fingers)}
"""


def robot_defaults_xml() -> str:
    """Return the ``<default>`` classes the robot's geoms use."""
    return f"""
<default class="robot">
  <joint armature="0.05" damping="1"/>
  <geom rgba="0.85 0.85 0.88 1" {ROBOT_COLLISION}/>
  <default class="gripper">
    <geom rgba="0.25 0.25 0.3 1"/>
  </default>
</default>
"""


def robot_actuators_xml(spec: RobotSpec) -> str:
    """Return the arm's joint servos and the gripper's opening servo (for ``<actuator>``).

    Each arm joint has two actuators sharing one control, the reference's speed (rad/s): an
    integrated-velocity servo (``kp`` times the reference's lead, the reference kept within
    the joint's range) and a velocity servo (``kv`` times the joint's speed error, its target
    speed filtered over ``damper_filter``). Damping
    against the reference's speed rather than against rest leaves no lag proportional to
    speed, which had tilted the tool by 8 degrees in 0.75 m/s moves. The gains are
    ``arm_kp`` and ``arm_kv`` for the strongest joint and scale with each joint's torque limit,
    so every servo saturates at the same error; with full gains a wrist joint chattered at its
    torque limit (its damping far too stiff for its inertia at the 2 ms step).
    """
    strongest = max(spec.joint_torque_limits)
    servos = []
    for joint, limit_deg, torque in zip(
        ARM_JOINTS, spec.joint_speed_limits, spec.joint_torque_limits, strict=True
    ):
        share = torque / strongest  # the gains scale with the joint's torque
        speed = math.radians(limit_deg) * spec.reference_speed_share
        limit = f'ctrlrange="{-speed:.6g} {speed:.6g}"'
        servos.append(
            f'<intvelocity name="{joint}" joint="{joint}" kp="{spec.arm_kp * share:.6g}" '
            f'inheritrange="1" {limit}/>\n'
            f'<general name="{joint}{DAMPER_SUFFIX}" joint="{joint}" dyntype="filterexact" '
            f'dynprm="{spec.damper_filter:g}" gainprm="{spec.arm_kv * share:.6g}" '
            f'biastype="affine" biasprm="0 0 -{spec.arm_kv * share:.6g}" {limit}/>'
        )
    arm = "\n".join(servos)
    grip_kp = 5.0 * spec.grip_force / spec.max_opening
    rate = 2.0 * spec.grip_reference_speed  # the opening is the sum of the fingers' strokes
    return f"""
{arm}
<intvelocity name="{GRIPPER_ACTUATOR}" tendon="opening" kp="{grip_kp:.1f}"
             actrange="0 {spec.max_opening}" ctrlrange="{-rate:.6g} {rate:.6g}"
             forcerange="{-spec.grip_force} {spec.grip_force}"/>
"""


def robot_coupling_xml() -> tuple[str, str]:
    """Return the ``<tendon>`` and ``<equality>`` bodies that couple the two fingers."""
    tendon = """
<fixed name="opening">
  <joint joint="finger_left" coef="1"/>
  <joint joint="finger_right" coef="1"/>
</fixed>
"""
    equality = '<joint joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0"/>'
    return tendon, equality
