"""Physics of the picking env under domain randomisation, and the stuck check on scripted picks.

Each check would have caught a bug that shipped: randomised masses without ``mj_setConst``
(unstable simulation, "Nan, Inf or huge value" warnings, the scripted picker failing), and a
stuck penalty on the close action of nearly every scripted far episode (fingertips pressed into
the table).
"""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from pick_helpers import play

from dqnlib.envs.pick import PickEnv, ScriptedPicker
from dqnlib.envs.pick import objects as objects_module
from dqnlib.envs.pick.env import CLOSE, MINUS_Z, STAY
from dqnlib.envs.pick.objects import ObjectSpec
from dqnlib.envs.pick.task import START_MODES

EPISODES = 15  # per start mode and object set (45 episodes, about 3 s on 2 cores)
TOLERANCE = 1  # randomised objects may lose at most one episode more than the default cube
UNSTABLE = "Nan, Inf or huge value"

OBJECT_SETS = {
    "default": ObjectSpec(),
    "mass 1-2 kg": ObjectSpec(mass_range=(1.0, 2.0)),
    "size, mass and friction": ObjectSpec(
        half_size_range=(0.01, 0.017), mass_range=(0.1, 2.0), friction_range=(0.5, 1.5)
    ),
}


def _warnings(env) -> int:
    """MuJoCo's warning counters (reset by each ``reset``; an automatic reset after a blow-up
    clears them and then counts that warning again, so a nonzero sum survives to the end)."""
    return sum(int(w.number) for w in env.data.warning)


def _scripted_episodes(objects: ObjectSpec, episodes: int, modes=START_MODES, **picker):
    """Per start mode: (wins, episodes with a MuJoCo warning, stuck steps)."""
    env = PickEnv(objects=objects)
    policy = ScriptedPicker.for_env(env)
    for name, value in picker.items():
        setattr(policy, name, value)
    out = {}
    for i, mode in enumerate(modes):
        wins = warned = stuck = 0
        for episode in range(episodes):
            won, stuck_steps = play(env, policy, 1000 * i + episode, mode)
            wins += won
            stuck += stuck_steps
            warned += _warnings(env) > 0
        out[mode] = (wins, warned, stuck)
    return out


@pytest.fixture(scope="module")
def default_results():
    return _scripted_episodes(OBJECT_SETS["default"], EPISODES)


@pytest.mark.parametrize("name", ["mass 1-2 kg", "size, mass and friction"])
def test_randomised_objects_are_picked_as_often_as_the_default_cube_without_warnings(
    name, default_results, capfd
):
    results = _scripted_episodes(OBJECT_SETS[name], EPISODES)
    for mode in START_MODES:
        wins, warned, _ = results[mode]
        default_wins = default_results[mode][0]
        assert default_wins == EPISODES, (mode, default_results)
        assert wins >= default_wins - TOLERANCE, (name, mode, results)
        assert warned == 0, (name, mode, results)
    assert UNSTABLE not in "".join(capfd.readouterr())


def test_the_warning_check_catches_randomised_masses_without_set_const(monkeypatch, capfd):
    # The bug as shipped: the model's derived constants stay those of the 0.1 kg box. Since
    # the speed-limited servos it shows from about 2 kg (at 1.5 kg before them).
    monkeypatch.setattr(objects_module.mujoco, "mj_setConst", lambda model, data: None)
    results = _scripted_episodes(ObjectSpec(mass_range=(5.0, 5.0)), 3, modes=("above",))
    _, warned, _ = results["above"]
    assert warned > 0, results
    assert UNSTABLE in "".join(capfd.readouterr())


@pytest.mark.parametrize(("half", "mass", "friction"), [(0.01, 2.0, 0.5), (0.017, 1.2, 1.4)])
def test_a_spawned_object_matches_a_model_compiled_with_its_properties(half, mass, friction):
    spec = ObjectSpec(
        half_size_range=(half, half), mass_range=(mass, mass), friction_range=(friction, friction)
    )
    env = PickEnv(objects=spec)
    env.reset(seed=0)
    compiled = PickEnv(objects=ObjectSpec(half_size=half, mass=mass, friction=friction)).model
    for field in (
        "geom_size",
        "geom_rbound",
        "geom_aabb",
        "geom_friction",
        "body_mass",
        "body_inertia",
        "body_subtreemass",
        "body_invweight0",
        "dof_invweight0",
        "dof_M0",
        "actuator_acc0",
        "tendon_invweight0",
    ):
        np.testing.assert_allclose(
            getattr(env.model, field), getattr(compiled, field), rtol=1e-9, atol=1e-12,
            err_msg=field,
        )  # fmt: skip
    nodes = env.objects._bvh  # the box's own bounding-volume node (the meshes' keep their size)
    np.testing.assert_allclose(env.model.bvh_aabb[nodes], compiled.bvh_aabb[nodes], rtol=1e-9)
    for _ in range(25):  # the box rests on its face: collision uses the new size
        env.step(STAY)
    z = env.objects.position(env.data)[2]
    assert abs(z - half) < 5e-4, (z, half)


@pytest.mark.parametrize("name", ["default", "size, mass and friction"])
def test_scripted_far_episodes_get_no_stuck_penalty(name):
    wins, warned, stuck = _scripted_episodes(OBJECT_SETS[name], EPISODES, modes=("far",))["far"]
    assert (wins, warned, stuck) == (EPISODES, 0, 0)


def test_closing_one_grid_step_lower_presses_the_fingertips_into_the_table_and_is_stuck():
    # Ignoring the fingertips, the picker descends to the 0.01 m grid level: the fingertips,
    # 12 mm below the tool point, press 2 mm into the table, and that is still penalised.
    results = _scripted_episodes(
        OBJECT_SETS["default"], 3, modes=("far",), fingertip_offset=0.0, table_clearance=0.0
    )
    wins, _, stuck = results["far"]
    assert wins == 3 and stuck >= 3, results


def test_pressing_the_closed_gripper_into_the_table_is_stuck():
    env = PickEnv()
    env.reset(seed=0, options={"start_mode": "far"})  # 30 cm above the table, off the object
    env.step(CLOSE)
    flags = [env.step(MINUS_Z)[4]["stuck"] for _ in range(40)]
    assert not any(flags[:25]) and all(flags[-5:]), flags


def test_small_cubes_start_in_grasp_with_the_fingertips_clear_of_the_table():
    env = PickEnv(objects=ObjectSpec(half_size_range=(0.01, 0.01)))
    obs, _ = env.reset(seed=0, options={"start_mode": "in_grasp"})
    fingertips = env.controller.tool_position(env.data)[2] - env.robot_spec.fingertip_offset
    assert fingertips > 0.001
    policy = ScriptedPicker.for_env(env)
    done, stuck = False, 0
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        stuck += info["stuck"]
        done = terminated or truncated
    assert info["is_success"] and stuck == 0


def test_the_fingers_keep_to_the_grippers_speed_limit_at_a_reference_share():
    # by default the reference runs at the stated 150 mm/s and the fingers peak at 191 mm/s
    from benchmarks.pick_physics import every_substep
    from dqnlib.envs.pick import RobotSpec
    from dqnlib.envs.pick.env import OPEN

    env = PickEnv(robot=RobotSpec(grip_reference_share=0.77))
    env.reset(seed=0, options={"start_mode": "far"})
    dofs = [int(env.model.joint(j).dofadr[0]) for j in ("finger_left", "finger_right")]
    speeds = []
    with every_substep(lambda m, d: speeds.append(np.abs(d.qvel[dofs]).max())):
        for action in [CLOSE] * 8 + [OPEN] * 8:
            env.step(action)
    spec = env.robot_spec
    assert max(speeds) <= spec.grip_speed
    assert max(speeds) > 0.9 * spec.grip_speed  # and near it: not slowed far below
