"""Cameras a pixel policy can learn from: the wrist camera sees past the palm and shows a
grasped object large, the scene camera frames the whole arm, and image + proprioception come
as one Dict observation.

What shipped: the palm filled the top third of the wrist image, the scene camera cut off the
upper arm, and image observations carried no gripper state.
"""

import numpy as np
import pytest

pytest.importorskip("dqnlib.envs.pick")

from dqnlib.envs.pick import OBS_LAYOUT, PROPRIO_FIELDS, ImageSpec, PickEnv
from dqnlib.envs.pick.camera import make_renderer
from dqnlib.envs.pick.env import CLOSE, PLUS_Z

ARM_GEOMS = ("base", "palm", "finger_left", "finger_right")


def _segmentation(env, camera: str, size: int = 84) -> np.ndarray:
    """The geom id seen at each pixel of ``camera`` (-1: nothing)."""
    try:
        renderer = make_renderer(env.model, size, size)
    except RuntimeError as err:
        pytest.skip(f"no working GL backend for offscreen rendering: {err}")
    renderer.enable_segmentation_rendering()
    renderer.update_scene(env.data, camera=camera)
    ids = renderer.render()[..., 0].copy()  # (object id, object type) per pixel
    renderer.close()
    return ids


def _held(env):
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    for _ in range(20):
        env.step(CLOSE)
    for _ in range(5):
        env.step(PLUS_Z)


def test_the_wrist_camera_sees_past_the_palm_and_a_held_object_large():
    env = PickEnv()
    env.reset(seed=0, options={"start_mode": "above"})
    ids = _segmentation(env, "wrist")
    assert np.mean(ids == env.model.geom("palm").id) < 0.01
    assert np.mean(ids == env.model.geom("object").id) > 0.01  # the box, 10 cm below
    _held(env)
    ids = _segmentation(env, "wrist")
    assert np.mean(ids == env.model.geom("object").id) > 0.10


def test_the_scene_camera_frames_the_whole_arm_and_the_object():
    env = PickEnv()
    env.reset(seed=0, options={"start_mode": "far"})
    ids = _segmentation(env, "scene")
    seen = {int(i) for i in np.unique(ids)}
    arm = [env.model.geom(name).id for name in ARM_GEOMS]
    arm += [g for g in range(env.model.ngeom) if env.model.geom_bodyid[g] in
            [env.model.body(f"link{k}").id for k in range(1, 6)]]  # fmt: skip
    assert set(arm) <= seen
    edge = np.concatenate([ids[0], ids[-1], ids[:, 0], ids[:, -1]])
    assert not set(arm) & {int(i) for i in edge}  # no part of the arm cut by the frame
    assert np.sum(ids == env.model.geom("object").id) >= 8  # a 30 mm cube at 84x84


def test_image_and_proprioception_come_as_one_dict_observation():
    try:
        env = PickEnv(observation="image+proprio")
    except RuntimeError as err:
        pytest.skip(f"no working GL backend for offscreen rendering: {err}")
    vector = PickEnv()
    obs, _ = env.reset(seed=3)
    reference, _ = vector.reset(seed=3)
    assert env.observation_space.contains(obs) and set(obs) == {"image", "proprio"}
    assert obs["image"].shape == ImageSpec().shape
    expected = np.concatenate([reference[OBS_LAYOUT[name]] for name in PROPRIO_FIELDS])
    np.testing.assert_array_equal(obs["proprio"], expected)
    closing = [env.step(CLOSE)[0]["proprio"] for _ in range(10)]
    opening = slice(*_offsets("opening"))
    assert closing[-1][opening] < closing[0][opening]  # the gripper's state is in it
    env.close()


def _offsets(field: str) -> tuple[int, int]:
    start = 0
    for name in PROPRIO_FIELDS:
        size = OBS_LAYOUT[name].stop - OBS_LAYOUT[name].start
        if name == field:
            return start, start + size
        start += size
    raise KeyError(field)
