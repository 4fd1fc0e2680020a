"""The command layer: a far or unreachable command is refused or limited before any motion,
the workspace is what the arm reaches with the tool down, and the joints keep to the VS060's
published speed limits over scripted picks at every step size.

What shipped: one command 0.67 m away moved the tool at 1.6-1.7 m/s and 143 m/s^2 into the
table, about a quarter of the workspace box was out of tool-down reach, silently, and the
joints' actual speeds passed their limits (J3 258 deg/s at 2 cm steps).
"""

import itertools

import numpy as np
import pytest

pytest.importorskip("mujoco")

from benchmarks.pick_physics import every_substep
from dqnlib.envs.pick import (
    START_MODES,
    CommandRefusedError,
    MotionLimits,
    PickEnv,
    ScriptedPicker,
    UnreachableTargetError,
)
from dqnlib.envs.pick.commands import CartesianCommand
from dqnlib.envs.pick.controller import IK_SEED
from dqnlib.envs.pick.env import mujoco

FAR = CartesianCommand((0.5, 0.2, 0.05))  # 0.38 m from the home start, in reach


def _tool_speeds(env, command: CartesianCommand, periods: int) -> np.ndarray:
    site = env.model.site("tool").id
    speeds = []

    def sample(m, d):
        velocity = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, velocity, 0)
        speeds.append(np.linalg.norm(velocity[3:]))

    with every_substep(sample):
        for _ in range(periods):
            env.send(command)
    return np.array(speeds)


def test_a_far_command_is_refused_before_any_motion():
    env = PickEnv(motion=MotionLimits(on_limit="refuse"))
    env.reset(seed=0, options={"start_mode": "far"})
    before = env.data.qpos.copy()
    with pytest.raises(CommandRefusedError, match="max_displacement") as refused:
        env.send(FAR)
    assert isinstance(refused.value, ValueError) and "\n" not in str(refused.value)
    np.testing.assert_array_equal(env.data.qpos, before)


def test_a_far_command_is_limited_to_the_tool_speed():
    env = PickEnv()
    env.reset(seed=0, options={"start_mode": "far"})
    start = np.array(env.command.tool_target)
    env.send(FAR)
    moved = np.linalg.norm(np.array(env.command.tool_target) - start)
    assert moved == pytest.approx(env.motion_limits.max_displacement)
    speeds = _tool_speeds(env, FAR, 40)  # sent again and again: the tool gets there
    # the path keeps below the limit, so the tool catching up with it stays within it
    assert speeds.max() <= env.motion_limits.tool_speed
    assert np.linalg.norm(env.controller.tool_position(env.data) - FAR.tool_target) < 0.005


def test_a_far_turn_is_refused_or_spread_and_the_tool_keeps_to_the_speed_limit():
    refusing = PickEnv(motion=MotionLimits(on_limit="refuse"))
    refusing.reset(seed=3, options={"start_mode": "far"})
    before = refusing.data.qpos.copy()
    with pytest.raises(CommandRefusedError, match="max_turn"):
        refusing.send(CartesianCommand(refusing.command.tool_target, yaw=1.0))
    np.testing.assert_array_equal(refusing.data.qpos, before)
    env = PickEnv()
    env.reset(seed=0, options={"start_mode": "far"})
    turned = CartesianCommand((0.55, -0.05, 0.22), yaw=1.0)  # far, and a turn of 57 degrees
    env.send(turned)
    assert env.command.yaw == pytest.approx(env.motion_limits.max_turn)
    speeds = _tool_speeds(env, turned, 40)
    assert speeds.max() <= env.motion_limits.tool_speed
    assert env.command.yaw == pytest.approx(1.0)


def test_an_unreachable_target_is_refused_or_clipped_into_reach():
    out_of_reach = CartesianCommand((0.62, 0.28, 0.35))
    env = PickEnv(motion=MotionLimits(on_limit="refuse", max_displacement=1.0))
    env.reset(seed=0, options={"start_mode": "far"})
    with pytest.raises(UnreachableTargetError, match="reach"):
        env.send(out_of_reach)
    clipping = PickEnv(motion=MotionLimits(max_displacement=1.0))
    clipping.reset(seed=0, options={"start_mode": "far"})
    clipping.send(out_of_reach)
    target = clipping.command.tool_target
    clipping.controller.solve(target, IK_SEED, 200)
    assert clipping.controller.residual < 1e-3  # the clipped target is reachable tool-down


def test_every_target_the_workspace_admits_is_reachable_tool_down():
    env = PickEnv()
    low, high = env.command_limits.low, env.command_limits.high
    grid = [np.linspace(a, b, 6) for a, b in zip(low, high, strict=True)]
    admitted = 0
    for point in itertools.product(*grid):
        if env.reach.contains(np.array(point)):
            admitted += 1
            env.controller.solve(point, IK_SEED, 200)
            assert env.controller.residual < 1e-3, point
    assert 0.6 < admitted / 6**3 < 0.9  # the box's far corners are cut off


def _joint_speed_peaks(step_size: float, episodes: int) -> tuple[np.ndarray, int]:
    env = PickEnv(step_size=step_size)
    picker = ScriptedPicker.for_env(env)
    peaks = np.zeros(6)

    def sample(m, d):
        np.maximum(peaks, np.abs(env.controller.joint_velocities(d)), out=peaks)

    picks = 0
    with every_substep(sample):
        for episode in range(episodes):
            mode = START_MODES[episode % len(START_MODES)]
            obs, _ = env.reset(seed=episode, options={"start_mode": mode})
            done = False
            while not done:
                obs, _, terminated, truncated, _ = env.step(picker(obs))
                done = terminated or truncated
            picks += 1
    return np.degrees(peaks), picks


@pytest.mark.parametrize("step_size", [0.01, 0.02, 0.03, 0.05])
def test_joint_speeds_stay_within_the_vs060_limits_over_scripted_picks(step_size):
    peaks, _ = _joint_speed_peaks(step_size, episodes=3)
    limits = np.asarray(PickEnv().robot_spec.joint_speed_limits)
    assert np.all(peaks <= limits), (peaks, limits)


@pytest.mark.long
@pytest.mark.parametrize("step_size", [0.01, 0.02, 0.03, 0.05])
def test_joint_speeds_stay_within_the_vs060_limits_over_fifty_picks(step_size):
    peaks, picks = _joint_speed_peaks(step_size, episodes=50)
    limits = np.asarray(PickEnv().robot_spec.joint_speed_limits)
    assert picks == 50 and np.all(peaks <= limits), (peaks, limits)
