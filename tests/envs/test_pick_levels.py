"""The named randomisation level ``standard`` (issue 37): every option on, at ranges no
narrower than the issue's floor; unknown names refused; the shipped policy, measured without
randomisation, refused under it."""

import math

import gymnasium as gym
import pytest

pytest.importorskip("dqnlib.envs.pick")  # through dqnlib: MUJOCO_GL set before MuJoCo loads

from dqnlib.envs.pick import PickEnv
from dqnlib.envs.pick.noise import SENSOR_NOISE
from dqnlib.envs.pick.objects import SHAPES, ObjectSpec
from dqnlib.policies.shipped import POLICY_DIR, load_policy


def _covers(span, low, high):
    return span[0] <= low and high <= span[1]


def test_standard_turns_on_every_option_at_least_as_wide_as_the_floor():
    env = PickEnv(objects=ObjectSpec(mass=0.2, half_size=0.014), randomisation="standard")
    spec, objects = env.randomiser.spec, env.objects.spec
    assert set(objects.shapes) == set(SHAPES) and len(SHAPES) == 5
    assert _covers(objects.mass_range, 0.5 * 0.2, 2.0 * 0.2)  # around the nominal given
    assert _covers(objects.half_size_range, 0.8 * 0.014, 1.2 * 0.014)
    assert _covers(objects.friction_range, 0.4, 1.2)
    assert _covers(objects.yaw_range, -math.pi / 2, math.pi / 2)
    assert _covers(spec.light_intensity, 0.5, 1.5)
    assert spec.object_colour and spec.object_texture and spec.sensor_noise and SENSOR_NOISE
    assert spec.camera_position >= 0.01 and spec.camera_angle >= math.radians(2.0)
    assert spec.latency == 1
    made = gym.make("dqnlib/Pick-v1", randomisation="standard").unwrapped
    assert made.randomiser.spec == spec


def test_an_unknown_level_is_refused_naming_the_levels():
    with pytest.raises(ValueError, match=r"must be one of \('standard',\), got 'wild'"):
        PickEnv(randomisation="wild")


@pytest.mark.skipif(not (POLICY_DIR / "vector.json").is_file(), reason="no shipped policy")
def test_the_shipped_policy_is_refused_under_standard():
    with pytest.raises(ValueError) as refused:
        load_policy("vector", env=PickEnv(randomisation="standard"))
    for setting in ("objects.shapes", "objects.mass", "randomisation.latency"):
        assert setting in str(refused.value)
