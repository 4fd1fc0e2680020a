"""Drive the arm with the policy dqnlib ships, through the command interface a robot bridge
implements: observe, choose an action, turn it into a Cartesian command, send it.

    python examples/pick_command_interface.py --episodes 10

On a real arm, replace ``SimulatedRobot`` with a class that implements
``dqnlib.envs.pick.bridge.RobotBridge``: ``status()`` from the joint encoders, the gripper
and a perception system's object pose (laid out as ``OBS_LAYOUT``), ``send(command)`` to the
arm's Cartesian streaming interface, once per ``control_period``. Needs the ``mujoco`` extra.
"""

import argparse
from dataclasses import dataclass

from dqnlib.envs.pick import START_MODES, PickEnv
from dqnlib.envs.pick.commands import ACTION_NAMES, apply_action
from dqnlib.envs.pick.sim_robot import SimulatedRobot
from dqnlib.policies.shipped import load_policy


@dataclass
class Args:
    episodes: int = 10  # episodes per start mode
    seed: int = 0  # seed of the first episode
    verbose: bool = False  # print every command sent


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in vars(Args()).items():
        kind = (lambda text: text.lower() in ("1", "true", "yes")) if isinstance(default, bool) \
            else type(default)  # fmt: skip
        parser.add_argument(f"--{name}", type=kind, default=default)
    return Args(**vars(parser.parse_args()))


if __name__ == "__main__":
    args = parse_args()
    policy = load_policy("vector")  # refuses a policy trained on another action set or layout
    robot = SimulatedRobot(PickEnv())
    print(f"policy trained {policy.card.trained['env_steps']:,} env steps; "
          f"control period {robot.control_period * 1000:.0f} ms")  # fmt: skip
    for index, mode in enumerate(START_MODES):
        wins = 0
        for episode in range(args.episodes):
            robot.reset(seed=args.seed + 1000 * index + episode, start_mode=mode)
            while not robot.done:
                action = policy(robot.observe())
                command = apply_action(robot.command(), action, robot.command_limits)
                if args.verbose:
                    print(f"{ACTION_NAMES[action]:>5s} -> {command}")
                robot.send(command)  # one control period
            wins += bool(robot.info["is_success"])
        print(f"{mode}: {wins}/{args.episodes} picked")
