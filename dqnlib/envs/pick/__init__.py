"""MuJoCo picking: an industrial arm with a parallel gripper picks a box (extra ``mujoco``).

Four replaceable parts, composed by ``PickEnv``: the robot (``robot.RobotSpec`` MJCF and
``controller.ArmController``), the cameras (``camera.CameraRig``), the object manager
(``objects.ObjectManager``) and the task (``task.PickTask``). Importing this package imports
MuJoCo; without it, ModuleNotFoundError says ``pip install dqnlib[mujoco]``.
"""

from dqnlib.envs.pick.camera import CameraRig, ImageSpec, preprocess
from dqnlib.envs.pick.controller import ArmController
from dqnlib.envs.pick.env import (
    ACTION_NAMES,
    DEPLOYABLE_FIELDS,
    DEPLOYABLE_SIZE,
    OBS_LAYOUT,
    OBS_SIZE,
    PROPRIO_FIELDS,
    PROPRIO_SIZE,
    PickEnv,
)
from dqnlib.envs.pick.limits import CommandRefusedError, MotionLimits, UnreachableTargetError
from dqnlib.envs.pick.objects import ObjectManager, ObjectSpec
from dqnlib.envs.pick.randomisation import RandomisationSpec
from dqnlib.envs.pick.robot import RobotSpec
from dqnlib.envs.pick.scene import PhysicsSpec
from dqnlib.envs.pick.scripted import ScriptedPicker
from dqnlib.envs.pick.task import START_MODES, PickState, PickTask, RewardTerms, TaskSpec

__all__ = [
    "ACTION_NAMES",
    "DEPLOYABLE_FIELDS",
    "DEPLOYABLE_SIZE",
    "OBS_LAYOUT",
    "OBS_SIZE",
    "PROPRIO_FIELDS",
    "PROPRIO_SIZE",
    "START_MODES",
    "ArmController",
    "CameraRig",
    "CommandRefusedError",
    "ImageSpec",
    "MotionLimits",
    "ObjectManager",
    "ObjectSpec",
    "PhysicsSpec",
    "PickEnv",
    "PickState",
    "PickTask",
    "RandomisationSpec",
    "RewardTerms",
    "RobotSpec",
    "ScriptedPicker",
    "TaskSpec",
    "UnreachableTargetError",
    "preprocess",
]
