"""Contacts a robotics user can trust: pads and table barely give, a squeeze is steady, and
pressing on the table through a held object counts as stuck.

What shipped: pads sank 2.8 mm into a box squeezed face-on (they breathed 2.8 mm at 3 Hz,
the finger damping fighting the contact), a closed gripper pressed down went 3.3 mm into the
table, and the stuck check ignored force passed through the object.
"""

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from benchmarks.pick_limits import grasp
from benchmarks.pick_physics import (
    pad_penetration,
    press_into_table,
    table_penetration_scripted,
    table_penetration_tilted,
)
from dqnlib.envs.pick import (
    ACTION_NAMES,
    ObjectSpec,
    PickEnv,
    PickTask,
    RandomisationSpec,
    ScriptedPicker,
    TaskSpec,
)

CLOSE, MINUS_Z = ACTION_NAMES.index("close"), ACTION_NAMES.index("-z")


@pytest.mark.parametrize("yaw", [0.0, math.pi / 4])
def test_pads_sink_less_than_a_millimetre_into_a_squeezed_box(yaw):
    assert pad_penetration(yaw) < 1.0


def test_a_squeeze_is_steady():
    env = PickEnv(objects=ObjectSpec(yaw_range=(0.0, 0.0)))
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    strokes = []
    for _ in range(60):
        env.step(CLOSE)
        strokes.append(env.data.qpos[env._finger_qadr].copy())
    strokes = np.array(strokes[30:])
    assert np.ptp(strokes, axis=0).max() < 1e-4  # metres: the fingers hold still


def test_the_box_and_gripper_barely_sink_into_the_table():
    depths = 1000 * table_penetration_scripted(episodes=6)
    assert np.percentile(depths, 99) < 0.5 and depths.max() < 1.0
    assert table_penetration_tilted() < 0.5
    assert press_into_table()["depth_mm"] < 1.0


def test_pressing_a_held_object_into_the_table_is_stuck():
    # A 48 mm cube held at its centre: the fingertips stay clear of the table, so only the
    # force passed through the object tells that the arm presses on the table.
    task = PickTask(TaskSpec(block_distance=1.0))  # only the force can call it stuck
    env = PickEnv(objects=ObjectSpec(half_size=0.024), task=task)
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    for _ in range(30):
        *_, info = env.step(CLOSE)
    assert not info["stuck"]  # holding the box still on the table is not pressing
    _, _, _, _, info = env.step(MINUS_Z)
    table = env.model.geom("table").id
    touching = {env.model.geom(g).name for c in env.data.contact[: env.data.ncon]
                for g in c.geom if table in c.geom}  # fmt: skip
    assert touching == {"table", "object"}
    assert info["stuck"] and env._last.object_press_force > task.spec.object_press_force


def _grasp_contact_frictions(env) -> set[float]:
    """The sliding frictions of every contact the object takes part in now."""
    obj = env.model.geom("object").id
    return {round(float(c.friction[0]), 6) for c in env.data.contact[: env.data.ncon]
            if obj in c.geom}  # fmt: skip


@pytest.mark.parametrize("friction", [0.2, 3.0])
def test_contact_friction_follows_the_object_and_the_pads(friction):
    env = PickEnv(objects=ObjectSpec(friction=friction),
                  randomisation=RandomisationSpec(pad_friction=(0.8, 0.8)))  # fmt: skip
    env.reset(seed=0, options={"start_mode": "in_grasp"})
    for _ in range(10):
        env.step(CLOSE)
    # the table's friction is 1: the pair with it has the object's; the pads' is the product
    assert _grasp_contact_frictions(env) == {round(friction, 6), round(0.8 * friction, 6)}


def test_a_heavy_slippery_cube_slips_from_the_grasp_and_a_grippy_one_holds():
    held = {}
    for friction in (0.05, 1.0):
        env = PickEnv(objects=ObjectSpec(mass=1.0, friction=friction))
        picker = ScriptedPicker.for_env(env)
        wins = 0
        for episode in range(4):
            obs, _ = env.reset(seed=episode, options={"start_mode": "in_grasp"})
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(picker(obs))
                done = terminated or truncated
            wins += info["is_success"]
        held[friction] = wins
    assert held == {0.05: 0, 1.0: 4}, held


def test_a_held_cube_creeps_less_than_a_fifth_of_a_millimetre_in_four_seconds_at_rest():
    facts = grasp()
    assert max(v for k, v in facts.items() if k.endswith("creep_mm")) < 0.2, facts
    assert max(v for k, v in facts.items() if k.endswith("sink_mm")) < 1.0, facts
