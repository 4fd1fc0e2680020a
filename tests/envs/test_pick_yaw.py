"""Yaw: the tool turns about the vertical, objects whose orientation matters (a long box, a
lying cylinder) are spawned at any yaw, and the scripted picker turns to grasp them."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pick_helpers import play

from dqnlib.envs.pick import MotionLimits, PickEnv, ScriptedPicker
from dqnlib.envs.pick.controller import TOOL_DOWN
from dqnlib.envs.pick.env import MINUS_YAW, OBS_LAYOUT, PLUS_YAW, STAY
from dqnlib.envs.pick.objects import SHAPES, ObjectSpec
from dqnlib.envs.pick.task import START_MODES


def _turned(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ TOOL_DOWN


def test_yaw_actions_turn_the_tool_by_their_step_up_to_the_limit():
    turns = MotionLimits(max_turn=np.pi / 12)  # a step larger than the default turn limit
    env = PickEnv(yaw_step=np.pi / 12, yaw_limit=np.pi / 4, motion=turns)
    env.reset(seed=0, options={"start_mode": "above"})
    yaws = []
    for action in [PLUS_YAW] * 4 + [MINUS_YAW]:
        obs, *_ = env.step(action)
        yaws.append(float(obs[OBS_LAYOUT["target_yaw"]][0]))
    np.testing.assert_allclose(yaws, [np.pi / 12, np.pi / 6, np.pi / 4, np.pi / 4, np.pi / 6])
    for _ in range(10):
        env.step(STAY)
    np.testing.assert_allclose(
        env.controller.tool_rotation(env.data), _turned(np.pi / 6), atol=2e-3
    )


@pytest.mark.parametrize(
    ("shape", "yaw", "grasp"),
    [("cube", 0.6, 0.6), ("cube", 1.0, 1.0 - np.pi / 2), ("long_box", 1.0, 1.0),
     ("long_box", -2.0, np.pi - 2.0), ("cylinder", 1.0, 1.0), ("hex_prism", 0.6, 0.6 - np.pi / 3),
     ("hex_bar", -2.0, np.pi - 2.0)],
)  # fmt: skip
def test_the_grasp_yaw_follows_each_shapes_symmetry(shape, yaw, grasp):
    env = PickEnv(objects=ObjectSpec(shapes=(shape,), yaw_range=(yaw, yaw)))
    obs, _ = env.reset(seed=0)
    assert float(obs[OBS_LAYOUT["object_yaw"]][0]) == pytest.approx(grasp, abs=1e-6)
    corner = 0.015 / np.cos(np.pi / 6)  # a hexagon's corner radius for 15 mm to its flats
    expected = {"cube": [0.015, 0.015, 0.015], "long_box": [0.0375, 0.015, 0.015],
                "cylinder": [0.0375, 0.015, 0.015], "hex_prism": [corner, 0.015, 0.015],
                "hex_bar": [0.0375, corner, 0.015]}[shape]  # fmt: skip
    np.testing.assert_allclose(obs[OBS_LAYOUT["object_extents"]], expected, rtol=1e-6)
    for _ in range(25):  # every shape rests on the table at its half height
        env.step(STAY)
    assert abs(env.objects.position(env.data)[2] - 0.015) < 5e-4


def _scripted(env, policy, mode, seeds):
    results = [play(env, policy, seed, mode) for seed in seeds]
    return sum(won for won, _ in results), sum(stuck for _, stuck in results)


@pytest.mark.parametrize("shape", SHAPES)
def test_the_scripted_picker_turns_to_pick_every_shape_from_every_start(shape):
    spec = ObjectSpec(shapes=(shape,), half_size_range=(0.01, 0.017), mass_range=(0.1, 2.0))
    env = PickEnv(objects=spec)
    policy = ScriptedPicker.for_env(env)
    for mode in START_MODES:
        assert _scripted(env, policy, mode, range(5)) == (5, 0), (shape, mode)


def test_a_long_box_across_the_fingers_cannot_be_picked_without_turning():
    env = PickEnv(objects=ObjectSpec(shapes=("long_box",), yaw_range=(np.pi / 2, np.pi / 2)))
    turning = ScriptedPicker.for_env(env)
    fixed = ScriptedPicker.for_env(env)
    fixed.yaw_step = 10.0  # never turns: every yaw error is within half a step
    assert _scripted(env, turning, "above", range(3))[0] == 3
    assert _scripted(env, fixed, "above", range(3))[0] == 0
