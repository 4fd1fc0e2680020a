"""Visual and sensor randomisation: each setting changes what it should and nothing else."""

import numpy as np
import pytest

pytest.importorskip("dqnlib.envs.pick")

from dqnlib.envs.pick import OBS_LAYOUT, PickEnv, RandomisationSpec
from dqnlib.envs.pick.noise import COMMAND_MASK, FLAG_FIELDS, SENSOR_NOISE
from dqnlib.envs.pick.scripted_check import scripted_success

ACTIONS = np.random.default_rng(0).integers(11, size=30)


def _rollout(env, seed=4):
    obs, _ = env.reset(seed=seed)
    observations, states = [obs], [env.data.qpos.copy()]
    for action in ACTIONS:
        obs, *_ = env.step(int(action))
        observations.append(obs)
        states.append(env.data.qpos.copy())
    return observations, np.array(states)


def _image_env(**kw):
    try:
        return PickEnv(observation="image", **kw)
    except RuntimeError as err:
        pytest.skip(f"no working GL backend for offscreen rendering: {err}")


def test_everything_is_off_by_default_and_an_empty_spec_changes_nothing():
    plain, plain_states = _rollout(PickEnv())
    empty, empty_states = _rollout(PickEnv(randomisation={}))
    np.testing.assert_array_equal(np.array(plain), np.array(empty))
    np.testing.assert_array_equal(plain_states, empty_states)


VISUAL = {
    "light_intensity": ({"light_intensity": (0.3, 1.5)}, ("light_diffuse",)),
    "light_position": ({"light_position": 0.2}, ("light_pos",)),
    "object_colour": ({"object_colour": True}, ("geom_rgba",)),
    "camera_position": ({"camera_position": 0.02}, ("cam_pos",)),
    "camera_angle": ({"camera_angle": 0.05}, ("cam_quat",)),
}


@pytest.mark.parametrize("name", VISUAL)
def test_a_visual_setting_changes_its_model_fields_and_the_image_not_the_physics(name):
    settings, fields = VISUAL[name]
    plain, randomised = PickEnv(), PickEnv(randomisation=settings)
    nominal = {f: getattr(plain.model, f).copy() for f in fields}
    seen = []
    for seed in (1, 2):
        randomised.reset(seed=seed)
        seen.append({f: getattr(randomised.model, f).copy() for f in fields})
    for f in fields:
        assert not np.array_equal(seen[0][f], nominal[f]) and not np.array_equal(
            seen[0][f], seen[1][f]
        ), f
    untouched = [f for f in ("light_diffuse", "light_pos", "geom_rgba", "cam_pos", "cam_quat",
                             "geom_matid") if f not in fields]  # fmt: skip
    for f in untouched:
        np.testing.assert_array_equal(getattr(randomised.model, f), getattr(plain.model, f), f)
    a, a_states = _rollout(PickEnv())
    b, b_states = _rollout(PickEnv(randomisation=settings))
    np.testing.assert_array_equal(np.array(a), np.array(b))  # vector observations: physics
    np.testing.assert_array_equal(a_states, b_states)
    above = {"start_mode": "above"}  # the wrist camera sees the object
    image_plain = _image_env().reset(seed=4, options=above)[0]
    image_randomised = _image_env(randomisation=settings).reset(seed=4, options=above)[0]
    assert not np.array_equal(image_plain, image_randomised)


def test_object_texture_is_on_in_some_episodes_and_off_in_others():
    env = PickEnv(randomisation={"object_texture": True})
    geom = env.model.geom("object").id
    materials = set()
    for seed in range(10):
        env.reset(seed=seed)
        materials.add(int(env.model.geom_matid[geom]))
    assert materials == {-1, env.model.material("object_checker").id}


def test_the_camera_jitter_stays_within_its_bounds():
    plain = PickEnv()
    env = PickEnv(randomisation={"camera_position": 0.01})
    for seed in range(5):
        env.reset(seed=seed)
        shift = np.abs(env.model.cam_pos - plain.model.cam_pos)
        assert shift.max() <= 0.01 and shift.max() > 0


def _clean(fields) -> np.ndarray:
    mask = COMMAND_MASK.copy()
    for name in fields:
        mask[OBS_LAYOUT[name]] = True
    return mask


def test_observation_noise_has_its_standard_deviation_and_leaves_the_state_alone():
    plain, plain_states = _rollout(PickEnv())
    noisy, noisy_states = _rollout(PickEnv(randomisation={"observation_noise": 0.05}))
    difference = np.array(noisy) - np.array(plain)
    clean = _clean(FLAG_FIELDS)  # flags and the command are never noisy
    assert np.all(difference[:, clean] == 0.0)
    assert difference[:, ~clean].std() == pytest.approx(0.05, rel=0.1)
    np.testing.assert_array_equal(plain_states, noisy_states)


@pytest.mark.parametrize("name", sorted(n for n in SENSOR_NOISE if n in OBS_LAYOUT))
def test_sensor_noise_has_each_channels_level(name):
    plain, _ = _rollout(PickEnv())
    noisy, _ = _rollout(PickEnv(randomisation={"sensor_noise": True}))
    difference = (np.array(noisy) - np.array(plain))[:, OBS_LAYOUT[name]]
    assert difference.std() == pytest.approx(SENSOR_NOISE[name], rel=0.35)


def test_image_noise_has_its_standard_deviation():
    plain = _image_env().reset(seed=4)[0].astype(float)
    noisy = _image_env(randomisation={"image_noise": 4.0}).reset(seed=4)[0].astype(float)
    inside = (plain > 20) & (plain < 235)  # away from clipping at 0 and 255
    assert (noisy - plain)[inside].std() == pytest.approx(4.0, rel=0.15)


@pytest.mark.parametrize("latency", [1, 3])
def test_latency_delays_the_measured_observation_and_never_the_command(latency):
    plain, plain_states = _rollout(PickEnv())
    late, late_states = _rollout(PickEnv(randomisation={"latency": latency}))
    for t, observation in enumerate(late):
        np.testing.assert_array_equal(observation[~COMMAND_MASK],
                                      plain[max(t - latency, 0)][~COMMAND_MASK])  # fmt: skip
        np.testing.assert_array_equal(observation[COMMAND_MASK], plain[t][COMMAND_MASK])
    np.testing.assert_array_equal(plain_states, late_states)  # the arm is not delayed


def test_actuation_delay_holds_each_command_back_and_shows_the_command_sent():
    plain, plain_states = _rollout(PickEnv())
    delayed, delayed_states = _rollout(PickEnv(randomisation={"actuation_delay": 2}))
    for t, observation in enumerate(delayed):
        np.testing.assert_array_equal(observation[COMMAND_MASK], plain[t][COMMAND_MASK])
    assert not np.array_equal(plain_states, delayed_states)


def test_the_scripted_picker_survives_a_step_of_latency_from_above():
    env = PickEnv(randomisation={"latency": 1})
    assert scripted_success(4, env=env)["above"] == 1.0


def test_randomisation_is_reproducible_from_the_seed():
    spec = {"light_intensity": (0.5, 1.5), "observation_noise": 0.01, "object_colour": True}
    a, b = PickEnv(randomisation=spec), PickEnv(randomisation=spec)
    np.testing.assert_array_equal(a.reset(seed=9)[0], b.reset(seed=9)[0])
    np.testing.assert_array_equal(a.model.geom_rgba, b.model.geom_rgba)


@pytest.mark.parametrize(
    ("settings", "message"),
    [({"latency": -1}, "latency"), ({"light_intensity": (2.0, 1.0)}, "light_intensity"),
     ({"actuation_delay": -1}, "actuation_delay"), ({"pad_friction": (2.0, 1.0)}, "pad_friction"),
     ({"observation_noise": -0.1}, "observation_noise"), ({"blur": 1}, "unknown keys")],
)  # fmt: skip
def test_bad_randomisation_settings_are_refused(settings, message):
    with pytest.raises(ValueError, match=message):
        RandomisationSpec.of(settings)
