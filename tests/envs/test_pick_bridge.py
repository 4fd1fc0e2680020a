"""The command interface: actions become Cartesian commands, the env follows commands as it
follows actions, a bridge loop picks, and the shipped policy is checked against its card."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("dqnlib.envs.pick")

from dqnlib.envs.pick import START_MODES, PickEnv, ScriptedPicker
from dqnlib.envs.pick.commands import (
    CLOSE,
    MINUS_YAW,
    OPEN,
    PLUS_X,
    PLUS_YAW,
    STAY,
    CartesianCommand,
    CommandLimits,
    apply_action,
)
from dqnlib.envs.pick.sim_robot import SimulatedRobot
from dqnlib.policies.shipped import POLICY_DIR, load_policy

LIMITS = CommandLimits(step_size=0.01, yaw_step=0.1, yaw_limit=0.15,
                       low=(0.0, -1.0, 0.0), high=(0.505, 1.0, 1.0))  # fmt: skip


def test_each_action_moves_the_command_as_named_within_its_limits():
    start = CartesianCommand((0.5, 0.0, 0.2), yaw=0.1, gripper_closed=False)
    assert apply_action(start, STAY, LIMITS) == start
    assert apply_action(start, PLUS_X, LIMITS).tool_target == (0.505, 0.0, 0.2)  # clipped
    assert apply_action(start, PLUS_YAW, LIMITS).yaw == pytest.approx(0.15)  # clipped
    assert apply_action(start, MINUS_YAW, LIMITS).yaw == pytest.approx(0.0)
    assert apply_action(start, CLOSE, LIMITS).gripper_closed
    assert not apply_action(apply_action(start, CLOSE, LIMITS), OPEN, LIMITS).gripper_closed
    with pytest.raises(ValueError, match="action"):
        apply_action(start, 11, LIMITS)


def test_sending_the_actions_commands_moves_the_env_exactly_as_the_actions_do():
    by_action, by_command = PickEnv(), PickEnv()
    by_action.reset(seed=2)
    by_command.reset(seed=2)
    for action in np.random.default_rng(1).integers(11, size=60):
        a = by_action.step(int(action))[0]
        command = apply_action(by_command.command, int(action), by_command.command_limits)
        b = by_command.send(command)[0]
        np.testing.assert_array_equal(a, b)


def test_a_command_that_is_not_finite_is_refused():
    env = PickEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.send(CartesianCommand((np.nan, 0.0, 0.2)))


def test_the_scripted_picker_picks_through_the_simulated_bridge():
    robot = SimulatedRobot(PickEnv())
    picker = ScriptedPicker.for_env(robot.env)
    for mode in START_MODES:
        robot.reset(seed=5, start_mode=mode)
        while not robot.done:
            command = apply_action(robot.command(), picker(robot.observe()), robot.command_limits)
            robot.send(command)
        assert robot.info["is_success"], mode


@pytest.mark.skipif(not (POLICY_DIR / "vector.json").is_file(), reason="no shipped policy")
def test_the_shipped_policy_picks_from_above_and_in_the_grasp():
    policy = load_policy("vector")
    env = PickEnv()
    for mode in ("above", "in_grasp"):
        wins = 0
        for episode in range(5):
            obs, _ = env.reset(seed=123_000 + episode, options={"start_mode": mode})
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(policy(obs))
                done = terminated or truncated
            wins += info["is_success"]
        assert wins >= 4, (mode, wins)


@pytest.mark.skipif(not (POLICY_DIR / "vector.json").is_file(), reason="no shipped policy")
def test_a_policy_is_refused_where_its_card_does_not_match(tmp_path):
    with pytest.raises(ValueError, match="step_size"):
        load_policy("vector", env=PickEnv(step_size=0.02))
    for suffix in (".pt", ".json"):
        shutil.copy(POLICY_DIR / f"vector{suffix}", tmp_path / f"vector{suffix}")
    card = json.loads((tmp_path / "vector.json").read_text())
    card["action_names"] = card["action_names"][:9]  # a policy from before the yaw actions
    (tmp_path / "vector.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="action_names"):
        load_policy("vector", directory=tmp_path)


@pytest.mark.skipif(not (POLICY_DIR / "vector.json").is_file(), reason="no shipped policy")
def test_the_command_interface_example_runs():
    result = subprocess.run(
        [sys.executable, "examples/pick_command_interface.py", "--episodes", "1"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert [line.split(":")[0] for line in result.stdout.splitlines()[1:]] == list(START_MODES)
