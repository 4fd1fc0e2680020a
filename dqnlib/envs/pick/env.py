"""The picking environment: the robot, camera, object manager and task composed as a gym env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from dqnlib.envs.pick import levels
from dqnlib.envs.pick._deps import mujoco
from dqnlib.envs.pick.camera import CELL_IMAGE, CameraRig, ImageSpec, make_renderer
from dqnlib.envs.pick.commands import *  # noqa: F403  (the action names, re-exported)
from dqnlib.envs.pick.commands import ACTION_NAMES, CartesianCommand, CommandLimits, apply_action
from dqnlib.envs.pick.contact_state import ContactReader
from dqnlib.envs.pick.contacts import ContactPairs
from dqnlib.envs.pick.controller import ArmController
from dqnlib.envs.pick.env_arguments import check_arguments
from dqnlib.envs.pick.limits import CommandGate, MotionLimits, ToolDownReach
from dqnlib.envs.pick.motion import ToolPath
from dqnlib.envs.pick.objects import ObjectManager, ObjectSpec
from dqnlib.envs.pick.observation import (  # noqa: F401  (re-exported)
    DEPLOYABLE_FIELDS,
    DEPLOYABLE_SIZE,
    OBS_LAYOUT,
    OBS_SIZE,
    OBSERVATIONS,
    PROPRIO_FIELDS,
    PROPRIO_INDEX,
    PROPRIO_OF,
    PROPRIO_SIZE,
    SENSOR_LAYOUT,
    SENSOR_SIZE,
)
from dqnlib.envs.pick.randomisation import RandomisationSpec, Randomiser
from dqnlib.envs.pick.robot import FINGER_JOINTS, RobotSpec
from dqnlib.envs.pick.scene import TABLE_GEOM, PhysicsSpec, scene_xml
from dqnlib.envs.pick.task import PickState, PickTask, RewardTerms

# Gap kept between the fingertips and the table (z = 0) at the start of an episode (m): an
# in-grasp start at the centre of a cube smaller than 28 mm would otherwise begin pressing.
START_TABLE_CLEARANCE = 0.002


class PickEnv(gym.Env):
    """Pick a box off the table with a six-joint arm and a parallel gripper.

    Actions (Discrete(11)): 0 stay, 1/2 +-x, 3/4 +-y, 5/6 +-z (each moves the tool-point target by
    ``step_size``), 7 open, 8 close, 9/10 +-yaw (turn the tool's target about the vertical by
    ``yaw_step``, within +-``yaw_limit``). Observations: the vector in ``OBS_LAYOUT`` (joint
    angles and velocities, tool point, its target and target yaw, gripper opening and command,
    object pose, object relative to the tool, the yaw to grasp the object at, its half extents,
    finger-pad contacts), or with ``observation="image"`` uint8 images (H, W, C) from the
    cameras in ``image``; ``"image+proprio"`` and ``"deployable"`` give a Dict of an image and
    a ``proprio`` vector (``observation.PROPRIO_FIELDS``, or for ``"deployable"`` what a real
    cell measures, ``DEPLOYABLE_FIELDS``: the arm's proprioception and command, the gripper's
    width and motor current, beside the fixed cell camera's image; no object state).
    ``info["start_mode"]`` names the episode's start; an in-grasp start
    begins turned to the object's grasp yaw.

    Args:
        observation: "vector", "image", "image+proprio" or "deployable".
        render_mode: None or "rgb_array" (the scene camera at ``render_size``).
        robot: the arm and gripper (``RobotSpec``); defaults when None.
        physics: the simulation's settings (``PhysicsSpec``); defaults when None.
        objects: the objects to pick (``ObjectSpec``); defaults when None.
        image: the cameras of image observations (``ImageSpec``); defaults when None.
        task: the task part (reward, start modes); ``PickTask()`` when None.
        step_size: Cartesian step of the target per move action (m).
        yaw_step: turn of the target per yaw action (rad); 7.5 degrees by default.
        yaw_limit: largest target yaw either way (rad); a half turn covers every grasp.
        max_episode_steps: episodes are truncated after this many steps.
        workspace: ((x, y, z) low, (x, y, z) high) bounds of the tool-point target (m). The
            default floor of z = 0 lets the pads press about 1 cm into the table (stuck).
            Targets are also kept within the arm's tool-down reach (``limits``), which cuts
            off the box's far corners.
        motion: the command layer's limits (``MotionLimits``: displacement per command, tool
            speed and acceleration, reach margin, clip or refuse); defaults when None.
        render_size: (height, width) of ``render()`` frames.
        randomisation: lighting, object look, camera jitter, pad friction, observation noise
            and latency, actuation delay (a ``RandomisationSpec`` or a dict of its fields; all
            off when None); or a level's name (``"standard"``: every option on, the objects'
            ranges too, ``levels.STANDARD``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012

    def __init__(
        self,
        observation: str = "vector",
        render_mode: str | None = None,
        *,
        robot: RobotSpec | None = None,
        physics: PhysicsSpec | None = None,
        objects: ObjectSpec | None = None,
        task: PickTask | None = None,
        image: ImageSpec | None = None,
        step_size: float = 0.01,
        yaw_step: float = np.pi / 24,
        yaw_limit: float = np.pi / 2,
        max_episode_steps: int = 200,
        workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = (
            (0.25, -0.30, 0.0),
            (0.65, 0.30, 0.40),
        ),
        render_size: tuple[int, int] = (240, 320),
        randomisation: RandomisationSpec | dict[str, Any] | str | None = None,
        motion: MotionLimits | None = None,
    ) -> None:
        randomisation, objects = levels.resolve(randomisation, objects)
        self.motion_limits = motion or MotionLimits()
        low, high = check_arguments(
            observation, render_mode, step_size, yaw_step, yaw_limit, max_episode_steps,
            render_size, workspace, self.motion_limits,
        )  # fmt: skip
        self.observation_kind = observation
        self.render_mode = render_mode
        self.robot_spec = robot or RobotSpec()
        self.physics = physics or PhysicsSpec()
        self.task = task or PickTask()
        self.objects = ObjectManager(objects)
        self.step_size = step_size
        self.yaw_step = yaw_step
        self.yaw_limit = yaw_limit
        self.max_episode_steps = max_episode_steps
        self._low, self._high = low, high
        self._render_size = render_size

        xml = scene_xml(
            self.robot_spec, self.physics, self.objects.body_xml(), self.objects.assets_xml()
        )
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.objects.bind(self.model)
        period = self.physics.timestep * self.physics.substeps
        self.controller = ArmController(self.model, self.robot_spec, period=period)
        limits = self.motion_limits
        self.reach = ToolDownReach(self.robot_spec, limits.reach_margin)
        self._gate = CommandGate(limits, self.reach, low, high)
        self._path = ToolPath(
            period,
            limits.tool_speed * limits.path_speed_share,
            limits.tool_acceleration * limits.path_acceleration_share,
        )
        self._finger_qadr = [int(self.model.joint(j).qposadr[0]) for j in FINGER_JOINTS]
        self._touch = ContactReader(self.model, TABLE_GEOM)
        self._obs = np.zeros(SENSOR_SIZE)
        self.randomiser = Randomiser(
            self.model, RandomisationSpec.of(randomisation), PROPRIO_OF.get(observation)
        )
        self.contacts = ContactPairs(self.model, TABLE_GEOM)

        self.camera: CameraRig | None = None
        self._frame_renderer = None
        if observation != "vector":
            self.image_spec = image or (CELL_IMAGE if observation == "deployable" else ImageSpec())
            self.camera = CameraRig(self.model, self.image_spec)
            pixels = gym.spaces.Box(0, 255, self.image_spec.shape, np.uint8)
            self.observation_space = pixels
            if observation in PROPRIO_OF:
                size = len(PROPRIO_OF[observation])
                proprio = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
                self.observation_space = gym.spaces.Dict({"image": pixels, "proprio": proprio})
        else:
            self.observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float32)
        self.action_space = gym.spaces.Discrete(len(ACTION_NAMES))

        self._target = np.zeros(3)
        self._yaw = 0.0
        self._closed = False
        self._steps = 0
        self._start_mode = ""
        self._rest_height = 0.0
        self._last: PickState | None = None

    # --- episode -------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode. ``options={"start_mode": ...}`` forces a start mode.

        Args:
            seed: seeds the env's random generator (None: it goes on).
            options: ``{"start_mode": name}`` forces one of ``START_MODES``.
        """
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.objects.spawn(m, d, self.np_random)
        self.randomiser.seed(seed)
        self.randomiser.episode(m)
        self.contacts.update(m)
        mode = (options or {}).get("start_mode") or self.task.sample_start_mode(self.np_random)
        start = self.task.start_tool_position(mode, self.objects.position(d))
        lowest = self.robot_spec.fingertip_offset + START_TABLE_CLEARANCE
        start[2] = max(start[2], lowest)  # the fingertips start clear of the table
        self._target = self.reach.clip(np.clip(start, self._low, self._high))
        self._path.reset(self._target)
        grasp = self.objects.grasp_yaw(d) if mode == "in_grasp" else 0.0
        self._yaw = float(np.clip(grasp, -self.yaw_limit, self.yaw_limit))
        self.controller.reset(d, self._target, self._yaw)
        self.randomiser.actuation.restart((self._target.copy(), self._yaw, False))
        d.qpos[self._finger_qadr] = self.robot_spec.finger_stroke
        self._closed = False
        self.controller.set_gripper(d, closed=False)
        mujoco.mj_forward(m, d)
        self._rest_height = float(self.objects.position(d)[2])
        self._steps = 0
        self._start_mode = mode
        self._last = self._state()
        return self.randomiser.observe(self._observe(), first=True), {"start_mode": mode}

    def step(
        self, action: int | np.integer | np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one discrete action for ``physics.substeps`` physics steps.

        Args:
            action: an index of ``ACTION_NAMES``.
        """
        n = len(ACTION_NAMES)
        if not (isinstance(action, (int, np.integer)) and 0 <= action < n) and not (
            isinstance(action, np.ndarray)
            and action.shape == ()
            and self.action_space.contains(action)
        ):
            raise ValueError(f"action must be an int in [0, {n}), got {action!r}")
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        command = apply_action(self.command, int(action), self.command_limits)
        return self._follow(command, refuse=False)

    @property
    def command(self) -> CartesianCommand:
        """The command the arm follows now: tool target, yaw and gripper."""
        return CartesianCommand(tuple(float(v) for v in self._target), self._yaw, self._closed)

    @property
    def command_limits(self) -> CommandLimits:
        """How far each action moves the command, and the workspace it stays within."""
        return CommandLimits(
            step_size=self.step_size,
            yaw_step=self.yaw_step,
            yaw_limit=self.yaw_limit,
            low=tuple(float(v) for v in self._low),
            high=tuple(float(v) for v in self._high),
        )

    def send(
        self, command: CartesianCommand
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Follow ``command`` for one control period (``physics.substeps`` physics steps), as
        ``step`` does for the command its action makes. Before any motion the target is kept
        in the workspace box and the yaw within ``yaw_limit``; a target out of the arm's
        tool-down reach or farther than ``motion.max_displacement`` from the current one, or a
        turn past ``motion.max_turn``, is clipped, or refused under
        ``motion.on_limit="refuse"``. The tool then heads for the
        target along a path that keeps the tool within ``motion.tool_speed`` and
        ``motion.tool_acceleration``.

        Args:
            command: The tool target, yaw and gripper state to follow.

        Returns:
            What ``step`` returns.

        Raises:
            ValueError: the command's target or yaw is not finite.
            CommandRefusedError: past a limit, under ``on_limit="refuse"``
                (``UnreachableTargetError`` for one out of reach); the arm has not moved.
        """
        return self._follow(command, refuse=self.motion_limits.on_limit == "refuse")

    def _follow(
        self, command: CartesianCommand, *, refuse: bool
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._last is None:
            raise RuntimeError("call reset() before send()")
        target = np.asarray(command.tool_target, float)
        if target.shape != (3,) or not np.all(np.isfinite(target)) or not np.isfinite(command.yaw):
            raise ValueError(f"command must hold a finite (x, y, z) target and yaw, got {command}")
        yaw = float(min(max(command.yaw, -self.yaw_limit), self.yaw_limit))
        turn = self._gate.check_turn(yaw, self._yaw, refuse=refuse)  # before any motion
        self._target = self._gate.check(target, self._target, refuse=refuse)
        self._yaw = turn
        self._closed = bool(command.gripper_closed)
        target, yaw, closed = self.randomiser.actuation.push(
            (self._target.copy(), self._yaw, self._closed)
        )  # the command sent ``actuation_delay`` steps ago
        self.controller.set_target(self.data, self._path.advance(target), yaw)
        self.controller.set_gripper(self.data, closed)
        self.controller.advance(self.model, self.data, self.physics.substeps)
        self._steps += 1
        self._last = self._state()
        terms = self.task.evaluate(self._last)
        truncated = self._steps >= self.max_episode_steps and not terms.is_success
        observation = self.randomiser.observe(self._observe(), first=False)
        return observation, terms.total, terms.is_success, truncated, self._info(terms)

    def _info(self, terms: RewardTerms) -> dict[str, Any]:
        return {
            "start_mode": self._start_mode,
            "is_success": terms.is_success,
            "lifted": terms.lifted,
            "stuck": terms.is_stuck,
        }

    # --- state and observation -----------------------------------------------------------
    def _state(self) -> PickState:
        d = self.data
        touch = self._touch.read(d)
        obj = self.objects.position(d)
        return PickState(
            tool=self.controller.tool_position(d).copy(),
            target=self._path.point.copy(),  # where the tool is being taken now
            object_position=obj.copy(),
            object_height=float(obj[2]) - self._rest_height,
            left_contact=touch.left,
            right_contact=touch.right,
            object_on_table=touch.object_on_table,
            floor_force=touch.robot_on_table,
            object_press_force=touch.through_object,
        )

    @property
    def last_state(self) -> PickState | None:
        """The task's view of the arm, object and contacts after the last reset or step."""
        return self._last

    def halt(self) -> None:
        """Stop the tool's path at once where the tool is (an emergency stop's brake); the
        next ``send`` or ``step`` starts from rest there."""
        self._target = self.reach.clip(self.controller.tool_position(self.data).copy())
        self._path.reset(self._target)
        self.randomiser.actuation.restart((self._target.copy(), self._yaw, self._closed))

    def _observe(self) -> np.ndarray | dict[str, np.ndarray]:
        if self.observation_kind == "image":
            return self.camera.observe(self.data)
        vector = self._vector()
        if self.observation_kind == "vector":
            return vector[:OBS_SIZE]
        proprio = vector[PROPRIO_OF[self.observation_kind]]
        return {"image": self.camera.observe(self.data), "proprio": proprio}

    def _vector(self) -> np.ndarray:
        """The sensor vector (``SENSOR_LAYOUT``): the vector observation, then the extras."""
        d, s, out = self.data, self._last, self._obs
        lay = SENSOR_LAYOUT
        obj = self.objects.position(d)
        out[lay["joint_pos"]] = self.controller.joint_positions(d)
        out[lay["joint_vel"]] = self.controller.joint_velocities(d)
        out[lay["tool"]] = s.tool
        out[lay["target"]] = self._target
        out[lay["target_yaw"]] = self._yaw
        out[lay["opening"]] = d.qpos[self._finger_qadr[0]] + d.qpos[self._finger_qadr[1]]
        out[lay["closed_command"]] = float(self._closed)
        out[lay["object_pos"]] = obj
        out[lay["object_quat"]] = self.objects.quaternion(d)
        out[lay["object_rel"]] = obj - s.tool
        out[lay["object_yaw"]] = self.objects.grasp_yaw(d)
        out[lay["object_extents"]] = self.objects.extents
        out[lay["finger_contacts"]] = (float(s.left_contact), float(s.right_contact))
        out[lay["gripper_current"]] = self.controller.gripper_force(d) / self.robot_spec.grip_force
        return out.astype(np.float32)

    @property
    def start_mode(self) -> str:
        """The current episode's start mode."""
        return self._start_mode

    # --- rendering -----------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """Return an RGB frame of the scene camera when ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        if self._frame_renderer is None:
            self._frame_renderer = make_renderer(self.model, *self._render_size)
        self._frame_renderer.update_scene(self.data, camera="scene")
        return self._frame_renderer.render().copy()

    def close(self) -> None:
        """Free the renderers' GL contexts."""
        if self.camera is not None:
            self.camera.close()
            self.camera = None
        if self._frame_renderer is not None:
            self._frame_renderer.close()
            self._frame_renderer = None
