"""The MuJoCo picking environment: API, physics, reward terms, start modes, scripted success."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

# Through dqnlib, so MUJOCO_GL defaults to egl on a headless machine before MuJoCo loads.
pytest.importorskip("dqnlib.envs.pick")

import gymnasium as gym
from gymnasium.utils.env_checker import check_env

from dqnlib.envs import PICK_ID, register_envs
from dqnlib.envs.pick import (
    OBS_LAYOUT,
    START_MODES,
    ImageSpec,
    ObjectManager,
    ObjectSpec,
    PickEnv,
    PickState,
    PickTask,
    ScriptedPicker,
    TaskSpec,
    preprocess,
)
from dqnlib.envs.pick.controller import TOOL_DOWN
from dqnlib.envs.pick.env import CLOSE, MINUS_Z, PLUS_X, STAY
from dqnlib.envs.pick.scripted_check import scripted_success

THESIS = TaskSpec(reward_scale=1.0)  # the thesis' magnitudes: +1000 bonus, approach <= 1


@pytest.fixture(scope="module")
def env():
    e = PickEnv()
    yield e
    e.close()


def _state(**kw):
    base = dict(
        tool=np.array([0.4, 0.0, 0.1]),
        target=np.array([0.4, 0.0, 0.1]),
        object_position=np.array([0.4, 0.0, 0.05]),
        object_height=0.0,
        left_contact=False,
        right_contact=False,
        object_on_table=True,
        floor_force=0.0,
    )
    base.update(kw)
    return PickState(**base)


# --- gymnasium API -------------------------------------------------------------------------
def test_check_env_passes_on_the_registered_env():
    register_envs()
    env = gym.make(PICK_ID)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.n == 11
    assert env.observation_space.shape == (37,)
    env.close()


def test_same_seed_same_episode_different_seed_different_object():
    def rollout(seed):
        e = PickEnv()
        obs, info = e.reset(seed=seed)
        rng = np.random.default_rng(0)
        observations, rewards = [obs], []
        for a in rng.integers(9, size=60):
            obs, r, term, trunc, _ = e.step(int(a))
            observations.append(obs)
            rewards.append(r)
            if term or trunc:
                break
        return np.array(observations), np.array(rewards), info["start_mode"]

    a, b, c = rollout(7), rollout(7), rollout(8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2] == b[2]
    assert not np.array_equal(a[0][0, OBS_LAYOUT["object_pos"]], c[0][0, OBS_LAYOUT["object_pos"]])


def test_observation_fields_match_the_simulation(env):
    obs, _ = env.reset(seed=3, options={"start_mode": "above"})
    np.testing.assert_allclose(
        obs[OBS_LAYOUT["tool"]], env.controller.tool_position(env.data), atol=1e-6
    )
    np.testing.assert_allclose(
        obs[OBS_LAYOUT["object_pos"]], env.objects.position(env.data), atol=1e-6
    )
    np.testing.assert_allclose(obs[OBS_LAYOUT["opening"]], [0.05], atol=1e-6)
    assert obs[OBS_LAYOUT["closed_command"]][0] == 0.0
    obs, *_ = env.step(CLOSE)
    assert obs[OBS_LAYOUT["closed_command"]][0] == 1.0
    assert obs[OBS_LAYOUT["opening"]][0] < 0.05  # the fingers started closing


def test_episodes_are_truncated_after_max_steps():
    e = PickEnv(max_episode_steps=5)
    e.reset(seed=0, options={"start_mode": "far"})
    flags = [e.step(STAY)[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]


# --- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize("action", [11, -1, 1.5, "1", np.array([1, 2]), None])
def test_actions_outside_the_space_raise(env, action):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_numpy_integer_actions_are_accepted(env):
    env.reset(seed=0)
    env.step(np.int64(PLUS_X))
    env.step(np.array(STAY))


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: PickEnv(observation="pixels"), "observation"),
        (lambda: PickEnv(render_mode="human"), "render_mode"),
        (lambda: PickEnv(step_size=0), "step_size"),
        (lambda: PickEnv(max_episode_steps=0), "max_episode_steps"),
        (lambda: PickEnv(render_size=(1000, 2000)), "render_size"),
        (lambda: ObjectSpec(mass=0.0), "mass"),
        (lambda: ObjectSpec(mass_range=(1.0, 0.5)), "mass_range"),
        (lambda: TaskSpec(start_weights={"far": 1, "nowhere": 1}), "start_weights"),
        (lambda: TaskSpec(start_weights={"far": 0}), "start_weights"),
        (lambda: TaskSpec(target_height=0), "target_height"),
        (lambda: TaskSpec(reward_scale=0), "reward_scale"),
        (lambda: ImageSpec(cameras=("top",)), "cameras"),
        (lambda: ImageSpec(crop=(0, 0, 100, 100)), "crop"),
    ],
)
def test_bad_arguments_raise_value_error_naming_them(make, name):
    with pytest.raises(ValueError, match=name):
        make()


def test_unknown_start_mode_option_raises(env):
    with pytest.raises(ValueError, match="mode"):
        env.reset(seed=0, options={"start_mode": "sideways"})


# --- reward terms (hand-computed) ----------------------------------------------------------
def test_approach_reward_grows_exponentially_as_the_tool_nears_the_object():
    task = PickTask(THESIS)
    near = task.evaluate(_state(object_position=np.array([0.4, 0.0, 0.05])))  # 5 cm away
    far = task.evaluate(_state(object_position=np.array([0.4, 0.0, 0.0])))  # 10 cm away
    assert near.approach == pytest.approx(math.exp(-1.0))
    assert far.approach == pytest.approx(math.exp(-2.0))
    assert near.total == pytest.approx(math.exp(-1.0))
    assert near.lift == near.success == near.stuck == 0.0


def test_lift_reward_needs_both_fingers_and_the_object_off_the_table():
    task = PickTask(THESIS)
    lifted = dict(left_contact=True, right_contact=True, object_on_table=False, object_height=0.05)
    terms = task.evaluate(_state(**lifted))
    assert terms.lifted and terms.approach == 0.0
    assert terms.lift == pytest.approx(2.0 * (1.0 + 0.05 / 0.10))
    for missing in ({"left_contact": False}, {"right_contact": False}, {"object_on_table": True}):
        terms = task.evaluate(_state(**{**lifted, **missing}))
        assert not terms.lifted and terms.lift == 0.0 and terms.approach > 0.0


def test_success_bonus_above_the_target_height_only_when_lifted():
    task = PickTask(THESIS)
    lifted = dict(left_contact=True, right_contact=True, object_on_table=False)
    win = task.evaluate(_state(object_height=0.12, **lifted))
    assert win.is_success
    assert win.total == pytest.approx(1000.0 + 2.0 * (1.0 + 1.2))
    assert not task.evaluate(_state(object_height=0.09, **lifted)).is_success
    # Flung above the height without a grasp: no success.
    assert not task.evaluate(_state(object_height=0.12, object_on_table=False)).is_success


def test_stuck_penalty_for_floor_pressing_and_for_a_blocked_tool():
    task = PickTask(THESIS)
    free = task.evaluate(_state(target=np.array([0.4, 0.0, 0.09])))  # normal 1 cm lag
    assert not free.is_stuck and free.stuck == 0.0
    pressing = task.evaluate(_state(floor_force=20.0))
    assert pressing.is_stuck and pressing.stuck == -5.0
    assert pressing.total == pytest.approx(math.exp(-1.0) - 5.0)
    assert not task.evaluate(_state(floor_force=4.0)).is_stuck  # a light touch is fine
    blocked = task.evaluate(_state(target=np.array([0.4, 0.0, 0.06])))  # 4 cm behind
    assert blocked.is_stuck


def test_reward_scale_multiplies_every_term_and_keeps_the_flags():
    states = [
        _state(),  # approach only
        _state(floor_force=20.0),  # approach and stuck
        _state(left_contact=True, right_contact=True, object_on_table=False, object_height=0.12),
    ]
    plain, scaled = PickTask(THESIS), PickTask()  # the default scale is 0.01
    for state in states:
        a, b = plain.evaluate(state), scaled.evaluate(state)
        for name in ("approach", "lift", "success", "stuck", "total"):
            assert getattr(b, name) == pytest.approx(0.01 * getattr(a, name))
        assert (a.lifted, a.is_success, a.is_stuck) == (b.lifted, b.is_success, b.is_stuck)
    assert scaled.evaluate(states[2]).success == pytest.approx(10.0)


# --- start modes ---------------------------------------------------------------------------
def test_start_modes_follow_the_weights():
    rng = np.random.default_rng(0)
    only_above = PickTask(TaskSpec(start_weights={"above": 1.0}))
    assert {only_above.sample_start_mode(rng) for _ in range(50)} == {"above"}
    task = PickTask(TaskSpec(start_weights={"far": 1, "above": 1, "in_grasp": 2}))
    draws = [task.sample_start_mode(rng) for _ in range(4000)]
    freq = {m: draws.count(m) / len(draws) for m in START_MODES}
    assert freq == pytest.approx({"far": 0.25, "above": 0.25, "in_grasp": 0.5}, abs=0.03)


@pytest.mark.parametrize("mode", START_MODES)
def test_each_start_mode_places_the_tool_as_described(env, mode):
    obs, info = env.reset(seed=11, options={"start_mode": mode})
    assert info["start_mode"] == mode and env.start_mode == mode
    tool, obj = obs[OBS_LAYOUT["tool"]], obs[OBS_LAYOUT["object_pos"]]
    expected = {
        "far": np.array(env.task.spec.home),
        "above": obj + np.array([0.0, 0.0, 0.10]),
        "in_grasp": obj,
    }[mode]
    np.testing.assert_allclose(tool, expected, atol=1e-3)
    yaw = float(obs[OBS_LAYOUT["target_yaw"]][0])
    grasp = float(obs[OBS_LAYOUT["object_yaw"]][0])
    assert yaw == pytest.approx(grasp if mode == "in_grasp" else 0.0, abs=1e-6)
    turn = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    np.testing.assert_allclose(env.controller.tool_rotation(env.data), turn @ TOOL_DOWN, atol=1e-3)
    assert env.step(STAY)[4]["start_mode"] == mode


# --- physics: stuck detection with the arm driven into the floor ---------------------------
def test_driving_the_gripper_into_the_table_is_detected_as_stuck():
    e = PickEnv()
    e.reset(seed=0, options={"start_mode": "far"})  # home is clear of the object
    stuck_flags, rewards = [], []
    for _ in range(40):
        obs, r, _, _, info = e.step(MINUS_Z)
        stuck_flags.append(info["stuck"])
        rewards.append(r)
    assert not any(stuck_flags[:20])  # 30 cm above the table: free motion, no penalty
    assert all(stuck_flags[-5:])  # target clamped at z = 0, pads pressed into the table
    tool_z = obs[OBS_LAYOUT["tool"]][2]
    assert 0.005 < tool_z < 0.02  # the table holds the pads (bottom 12 mm below the tool point)
    assert rewards[-1] < 0.0


def test_a_target_out_of_reach_is_kept_within_reach_and_followed():
    e = PickEnv(workspace=((0.25, -0.3, 0.0), (1.5, 0.3, 0.4)))
    e.reset(seed=0, options={"start_mode": "far"})
    flags = [e.step(PLUS_X)[4]["stuck"] for _ in range(70)]
    target = e.command.tool_target
    assert target[0] == pytest.approx(e.reach.radius(target[2]))  # stopped at the reach
    assert not any(flags)  # the tool follows it: never blocked


# --- object manager ------------------------------------------------------------------------
def test_object_spawn_draws_within_ranges_and_applies_randomisation():
    spec = ObjectSpec(
        half_size_range=(0.01, 0.02), mass_range=(0.2, 0.3), friction_range=(0.5, 0.6)
    )
    e = PickEnv(objects=spec)
    sizes = []
    for seed in range(10):
        e.reset(seed=seed)
        m, pos = e.model, e.objects.position(e.data)
        half = e.objects.half_size(m)
        sizes.append(half)
        assert 0.01 <= half <= 0.02 and pos[2] == pytest.approx(half)
        assert spec.x_range[0] <= pos[0] <= spec.x_range[1]
        assert spec.y_range[0] <= pos[1] <= spec.y_range[1]
        body = m.body("object").id
        assert 0.2 <= m.body_mass[body] <= 0.3
        assert 0.5 <= m.geom_friction[m.geom("object").id, 0] <= 0.6
    assert len(set(sizes)) == 10


def test_object_manager_needs_bind_before_use():
    with pytest.raises(RuntimeError, match="bind"):
        ObjectManager().position(None)


# --- scripted controller: the task is solvable from every start ---------------------------
def test_scripted_picker_lifts_the_object_from_every_start_mode():
    rates = scripted_success(episodes=20, seed=0)
    assert all(rates[mode] >= 0.95 for mode in START_MODES), rates


def test_successful_episode_ends_with_the_bonus_and_lift_rewards_before_it():
    e = PickEnv(task=PickTask(THESIS))
    policy = ScriptedPicker()
    obs, _ = e.reset(seed=4, options={"start_mode": "in_grasp"})
    lifted_rewards = []
    for _ in range(200):
        obs, r, term, trunc, info = e.step(policy(obs))
        if info["lifted"] and not term:
            lifted_rewards.append(r)
        if term or trunc:
            break
    assert term and not trunc and info["is_success"]
    assert r >= 1000.0
    assert lifted_rewards and all(2.0 <= x <= 4.0 for x in lifted_rewards)
    assert lifted_rewards == sorted(lifted_rewards)  # grows with the height
    assert obs[OBS_LAYOUT["object_pos"]][2] > 0.015 + 0.10


def test_scripted_picker_rejects_other_observations():
    with pytest.raises(ValueError, match="observation"):
        ScriptedPicker()(np.zeros(5))


# --- images --------------------------------------------------------------------------------
def test_preprocess_crop_resize_and_grayscale_by_hand():
    image = np.zeros((4, 4, 3), np.uint8)
    image[:2, :2] = (255, 0, 0)  # red top-left quadrant
    gray = preprocess(image, (2, 2), grayscale=True)
    assert gray.shape == (2, 2, 1) and gray.dtype == np.uint8
    assert gray[0, 0, 0] == round(0.299 * 255) and gray[1, 1, 0] == 0
    crop = preprocess(image, (1, 1), grayscale=False, crop=(0, 0, 2, 2))
    np.testing.assert_array_equal(crop[0, 0], (255, 0, 0))
    up = preprocess(np.array([[[0, 0, 0], [100, 100, 100]]], np.uint8), (1, 4), grayscale=False)
    np.testing.assert_array_equal(up[0, :, 0], [0, 25, 75, 100])  # pixel-centre bilinear


def _image_env(**kw):
    try:
        return PickEnv(**kw)
    except RuntimeError as err:
        pytest.skip(f"no working GL backend for offscreen rendering: {err}")


def test_image_observation_shape_dtype_and_render():
    e = _image_env(observation="image", render_mode="rgb_array")
    obs, _ = e.reset(seed=0)
    assert obs.shape == (84, 84, 3) and obs.dtype == np.uint8  # the wrist camera, RGB
    assert e.observation_space.contains(obs)
    obs2, *_ = e.step(MINUS_Z)
    assert e.observation_space.contains(obs2) and not np.array_equal(obs, obs2)
    frame = e.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 5
    e.close()
    both = _image_env(observation="image", image=ImageSpec(cameras=("scene", "wrist")))
    assert both.reset(seed=0)[0].shape == (84, 84, 6)
    both.close()
    gray = _image_env(observation="image", image=ImageSpec(grayscale=True))
    assert gray.reset(seed=0)[0].shape == (84, 84, 1)
    gray.close()


def test_missing_gl_backend_raises_naming_mujoco_gl():
    code = (
        "from dqnlib.envs.pick import PickEnv\n"
        "try:\n"
        "    PickEnv(observation='image')\n"
        "except RuntimeError as err:\n"
        "    print(err)\n"
    )
    broken = {**os.environ, "MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_DIRS": "/nonexistent"}
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=broken, timeout=120
    )
    assert result.returncode == 0, result.stderr
    if not result.stdout:
        pytest.skip("EGL worked even without vendor libraries on this machine")
    assert "MUJOCO_GL" in result.stdout and "egl, osmesa, glfw" in result.stdout
