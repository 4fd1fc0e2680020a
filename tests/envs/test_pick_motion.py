"""The arm moves as a real one can: smooth tool speed, joint speeds and torques within their
limits, a held box kept through fast moves.

Each check would have caught what shipped: a position target jumping 1 cm every 40 ms (tool
speed saw-toothing 0.17-0.30 m/s against 0.25 commanded), no joint speed or torque limit
(471 N m on J3 under random actions), and a held 0.5 kg box dropped in 0.75 m/s swings.
"""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from benchmarks.pick_physics import every_substep, motion, slip
from dqnlib.envs.pick import ACTION_NAMES, MotionLimits, PickEnv, RobotSpec


@pytest.mark.parametrize("step_size", [0.01, 0.03])
def test_a_straight_move_runs_at_the_commanded_speed_without_jolts(step_size):
    facts = motion(step_size)
    # a 3 cm step asks for 0.75 m/s: the tool keeps to its path's share of the limit instead
    limits = MotionLimits()
    expected = min(facts["commanded_speed"], limits.tool_speed * limits.path_speed_share)
    assert expected * 0.97 < facts["speed_min"] <= facts["speed_max"] < expected * 1.15, facts
    assert facts["accel_peak"] < 1.1 * limits.tool_acceleration, facts


def test_random_actions_keep_every_joint_within_its_speed_and_torque_limits():
    spec = RobotSpec()
    env = PickEnv(robot=spec)
    speed_limit = np.radians(spec.joint_speed_limits)
    torque_limit = np.asarray(spec.joint_torque_limits)
    rng = np.random.default_rng(0)
    speeds, torques, references = [], [], []

    def sample(m, d):
        speeds.append(np.abs(env.controller.joint_velocities(d)))
        torques.append(np.abs(d.qfrc_actuator[env.controller._vadr]))

    with every_substep(sample):
        for episode in range(6):
            env.reset(
                seed=episode, options={"start_mode": ("far", "above", "in_grasp")[episode % 3]}
            )
            before = env.controller.joint_references(env.data).copy()
            for _ in range(120):
                env.step(int(rng.integers(env.action_space.n)))
                after = env.controller.joint_references(env.data).copy()
                references.append(np.abs(after - before))
                before = after
    period = env.physics.timestep * env.physics.substeps
    assert np.all(np.max(references, axis=0) <= speed_limit * period * (1 + 1e-6))
    assert np.all(np.max(torques, axis=0) <= torque_limit + 1e-6)
    assert np.all(np.max(speeds, axis=0) <= 1.1 * speed_limit)


def test_the_speed_limit_spreads_a_large_jump_over_several_periods_on_one_path():
    spec = RobotSpec(joint_speed_limits=(20.0,) * 6, reference_speed_share=1.0)
    env = PickEnv(robot=spec, step_size=0.05)
    env.reset(seed=0, options={"start_mode": "above"})
    start = env.controller.joint_references(env.data).copy()
    env.step(ACTION_NAMES.index("+y"))
    moved = env.controller.joint_references(env.data) - start
    goal = env.controller.joint_target - start
    period = env.physics.timestep * env.physics.substeps
    assert np.max(np.abs(moved)) == pytest.approx(np.radians(20.0) * period, rel=1e-6)
    cosine = moved @ goal / (np.linalg.norm(moved) * np.linalg.norm(goal))
    assert cosine > 0.9999  # the joints scaled together: the same direction as the full move


@pytest.mark.parametrize("mass", [0.1, 0.5])
def test_a_held_box_stays_in_the_grasp_through_fast_swings(mass):
    facts = slip(mass)
    assert facts["held"] == 1.0 and facts["dropped"] == 0.0, facts
    assert facts["slip_mm"] < 15.0, facts
