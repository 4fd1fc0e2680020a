"""The bridge as a driver author sees it: typed status, limits applied in the bridge, stop,
e-stop and watchdog bringing the arm to rest, one-line faults at every stage, real-time
pacing measured, reset and success signals."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from dqnlib.envs.pick import PickEnv, ScriptedPicker
from dqnlib.envs.pick.bridge import BridgeLimits, RobotFaultError, RobotState
from dqnlib.envs.pick.commands import CartesianCommand, apply_action
from dqnlib.envs.pick.pacing import Pacer
from dqnlib.envs.pick.sim_robot import FAULT_STAGES, SimulatedRobot

AWAY = CartesianCommand((0.45, 0.15, 0.25))  # 0.18 m from the home start


def _at_rest(robot) -> bool:
    return float(np.abs(robot.status().joint_velocities).max()) < 0.01


def _robot(**kw) -> SimulatedRobot:
    robot = SimulatedRobot(PickEnv(), **kw)
    robot.reset(seed=0, start_mode="far")
    return robot


def test_the_status_is_typed_and_the_bridge_limits_the_commanded_speed():
    robot = _robot(limits=BridgeLimits(tool_speed=0.2))
    status = robot.status()
    assert status.state is RobotState.READY and status.joint_positions.shape == (6,)
    assert status.gripper_opening == pytest.approx(0.05, abs=1e-3) and not status.success
    before = np.array(robot.command().tool_target)
    for _ in range(5):
        robot.send(AWAY)
        after = np.array(robot.command().tool_target)
        assert np.linalg.norm(after - before) <= 0.2 * robot.control_period + 1e-9
        before = after
    assert robot.status().state is RobotState.MOVING and robot.status().time == pytest.approx(0.2)


@pytest.mark.parametrize("how", ["stop", "watchdog", "estop"])
def test_a_stop_an_estop_or_a_silent_stream_brings_the_arm_to_rest(how):
    robot = _robot()
    for _ in range(6):
        robot.send(AWAY)  # moving at speed
    assert not _at_rest(robot)
    if how == "stop":
        robot.stop()
    elif how == "estop":
        robot.estop()
    for _ in range(15):  # no command comes: 0.6 s, past the 0.2 s watchdog
        robot.hold()
    assert _at_rest(robot)
    expected = {"stop": RobotState.STOPPED, "watchdog": RobotState.STOPPED,
                "estop": RobotState.ESTOPPED}  # fmt: skip
    assert robot.status().state is expected[how]
    if how == "estop":
        with pytest.raises(RobotFaultError, match="estopped"):
            robot.send(AWAY)
        robot.reset(seed=0, start_mode="far")  # only a reset clears an e-stop
    robot.send(AWAY)
    assert robot.status().state is RobotState.MOVING


@pytest.mark.parametrize("stage", FAULT_STAGES)
def test_a_fault_at_each_stage_is_one_line_refuses_commands_and_a_reset_clears_it(stage):
    robot = SimulatedRobot(PickEnv(), faults={stage: "encoder lost"})
    calls = {"reset": lambda: robot.reset(seed=0, start_mode="far"), "status": robot.status,
             "send": lambda: robot.send(AWAY), "hold": robot.hold, "stop": robot.stop}  # fmt: skip
    with pytest.raises(RobotFaultError, match=f"^{stage}: encoder lost$") as fault:
        for name in FAULT_STAGES:  # the stages in order up to the faulty one
            calls[name]()
    assert "\n" not in str(fault.value)
    assert robot.state is RobotState.FAULT
    with pytest.raises(RobotFaultError, match="refused: the robot is fault"):
        robot.send(AWAY)
    robot.reset(seed=0, start_mode="far")
    assert robot.send(AWAY).state is RobotState.MOVING and robot.status().fault == ""


def test_pressing_on_the_table_is_a_protective_stop():
    robot = _robot(limits=BridgeLimits(contact_force=5.0))
    target = np.array(robot.command().tool_target)
    with pytest.raises(RobotFaultError, match="protective stop"):
        for _ in range(60):
            target[2] = -0.05
            robot.send(CartesianCommand(tuple(target)))
    assert robot.state is RobotState.FAULT


def test_the_scripted_picker_picks_through_the_bridge_and_success_is_signalled():
    robot = SimulatedRobot(PickEnv())
    picker = ScriptedPicker.for_env(robot.env)
    status = robot.reset(seed=3, start_mode="above")
    while not robot.done:
        action = picker(status.vector)
        status = robot.send(apply_action(robot.command(), action, robot.command_limits))
    assert status.success


def test_real_time_pacing_keeps_the_period_and_measures_its_jitter():
    robot = _robot(real_time=True)
    for _ in range(10):
        robot.send(AWAY)
    jitter = robot.jitter()
    assert jitter["periods"] == 10
    assert jitter["mean"] == pytest.approx(robot.control_period, rel=0.25)


def test_the_pacer_waits_out_each_period_and_a_late_one_does_not_shorten_the_next():
    now = [0.0]
    pacer = Pacer(0.04, clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))
    pacer.start()
    now[0] += 0.01
    pacer.wait()  # early: sleeps to 0.04
    now[0] += 0.07
    pacer.wait()  # late: 0.07 s
    pacer.wait()  # the next starts at once and lasts a full period
    assert pacer.periods == pytest.approx([0.04, 0.07, 0.04])
    assert pacer.jitter()["worst"] == pytest.approx(0.03)
