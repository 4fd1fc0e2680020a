"""The deployable observation (issue 37): what a real cell measures, the arm's proprioception and
command, the gripper's width and motor current, and a fixed cell camera that keeps the object in
view from every start mode and shows a lift; no object state, no pad contacts."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("dqnlib.envs.pick")

from benchmarks.pick_camera import lift, visibility
from dqnlib.envs.pick import START_MODES, PickEnv
from dqnlib.envs.pick.env import CLOSE
from dqnlib.envs.pick.noise import SENSOR_NOISE
from dqnlib.envs.pick.observation import (
    DEPLOYABLE_FIELDS,
    DEPLOYABLE_INDEX,
    SENSOR_LAYOUT,
    SENSOR_SIZE,
)


def _env(**kwargs) -> PickEnv:
    try:
        return PickEnv(observation="deployable", **kwargs)
    except RuntimeError as err:
        pytest.skip(f"no working GL backend for offscreen rendering: {err}")


def _slot(name: str) -> np.ndarray:
    """Where ``name`` sits in the deployable proprio vector."""
    return np.isin(DEPLOYABLE_INDEX, np.arange(SENSOR_SIZE)[SENSOR_LAYOUT[name]])


def test_the_deployable_observation_holds_the_cell_image_and_the_robots_own_sensors():
    env = _env()
    obs, _ = env.reset(seed=0, options={"start_mode": "above"})
    assert env.observation_space.contains(obs)
    assert obs["image"].shape == (84, 84, 3)
    assert "object_pos" not in DEPLOYABLE_FIELDS and "finger_contacts" not in DEPLOYABLE_FIELDS
    sensors = env._vector()
    expected = np.concatenate([sensors[SENSOR_LAYOUT[name]] for name in DEPLOYABLE_FIELDS])
    np.testing.assert_array_equal(obs["proprio"], expected)
    env.close()


def test_the_proprio_part_does_not_change_with_the_object():
    # a far start is the home pose whatever the object: only the image may tell them apart
    env = _env()
    first, _ = env.reset(seed=0, options={"start_mode": "far"})
    other, _ = env.reset(seed=1, options={"start_mode": "far"})
    assert not np.array_equal(env.objects.position(env.data), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(first["proprio"], other["proprio"], atol=1e-6)
    assert np.abs(first["image"].astype(int) - other["image"]).max() > 100
    env.close()


def test_the_gripper_current_reads_the_squeeze():
    env = _env()
    obs, _ = env.reset(seed=0, options={"start_mode": "in_grasp"})
    current = _slot("gripper_current")
    assert abs(obs["proprio"][current][0]) < 0.05  # open, at rest
    for _ in range(10):
        obs, *_ = env.step(CLOSE)
    # squeezing the object: the servo at its force cap, the whole current, closing (negative)
    assert obs["proprio"][current][0] == pytest.approx(-1.0, abs=0.02)
    env.close()


def test_the_cell_camera_sees_the_object_from_every_start_and_the_lift():
    env = _env()
    seen = visibility(env, "cell", episodes=4)
    for mode in START_MODES:
        assert seen[f"{mode}_in_view"] == 1.0 and seen[f"{mode}_at_edge"] == 0.0, seen
        assert seen[f"{mode}_pixels_min"] >= 10, seen
    lifted, _ = lift(env, episodes=1)
    assert lifted["lift_episodes"] == 1 and lifted["lift_change_mean"] > 3.0, lifted
    env.close()


def test_noise_reaches_the_deployable_sensors_but_never_the_command():
    env = _env(randomisation={"sensor_noise": True, "observation_noise": 0.01})
    obs, _ = env.reset(seed=0, options={"start_mode": "above"})
    exact = env._vector()[DEPLOYABLE_INDEX]
    for name in ("target", "target_yaw", "closed_command"):
        np.testing.assert_array_equal(obs["proprio"][_slot(name)], exact[_slot(name)])
    for name in ("joint_pos", "opening", "gripper_current"):
        assert np.all(obs["proprio"][_slot(name)] != exact[_slot(name)]), name
    env.close()


def test_the_gripper_current_reading_has_its_sensor_noise_level():
    plain, noisy = _env(), _env(randomisation={"sensor_noise": True})
    slot, differences = _slot("gripper_current"), []
    for env in (plain, noisy):
        env.reset(seed=3, options={"start_mode": "in_grasp"})
    for _ in range(40):
        a, *_ = plain.step(CLOSE)
        b, *_ = noisy.step(CLOSE)
        differences.append(b["proprio"][slot][0] - a["proprio"][slot][0])
    assert np.std(differences) == pytest.approx(SENSOR_NOISE["gripper_current"], rel=0.35)
