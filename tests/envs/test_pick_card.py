"""The shipped policy's card check (issue 37): everything the policy depends on is compared,
each mismatch named on one line; ranges inside the trained ones are accepted; gym.make's
wrappers are looked through; a bridge is checked by the description it declares."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import pytest

pytest.importorskip("dqnlib.envs.pick")  # through dqnlib: MUJOCO_GL set before MuJoCo loads

from dqnlib.envs.pick import PickEnv
from dqnlib.envs.pick.description import describe, mismatches
from dqnlib.envs.pick.objects import ObjectSpec
from dqnlib.envs.pick.robot import RobotSpec
from dqnlib.envs.pick.scene import PhysicsSpec
from dqnlib.envs.pick.sim_robot import SimulatedRobot
from dqnlib.envs.pick.task import PickTask, TaskSpec
from dqnlib.policies.shipped import POLICY_DIR, PolicyCard, load_policy

SHIPPED = pytest.mark.skipif(not (POLICY_DIR / "vector.json").is_file(), reason="no policy")

REFUSED = {
    "the image observation": (dict(observation="image"), "observation.kind"),
    "image and proprioception": (dict(observation="image+proprio"), "observation.kind"),
    "the deployable observation": (dict(observation="deployable"), "observation.kind"),
    "a longer upper arm": (dict(robot=RobotSpec(upper_arm=0.35)), "robot.upper_arm"),
    "a weaker gripper": (dict(robot=RobotSpec(grip_force=10.0)), "robot.grip_force"),
    "a shorter stroke": (dict(robot=RobotSpec(finger_stroke=0.015)), "robot.finger_stroke"),
    "another timestep": (
        dict(physics=PhysicsSpec(timestep=0.001, substeps=40)),
        "physics.timestep",
    ),
    "another reward": (dict(task=PickTask(TaskSpec(success_bonus=500.0))), "task.success_bonus"),
    "other shapes": (dict(objects=ObjectSpec(shapes=("cube", "cylinder"))), "objects.shapes"),
    "heavier objects": (dict(objects=ObjectSpec(mass_range=(0.05, 2.0))), "objects.mass"),
    "a wider spawn yaw": (dict(objects=ObjectSpec(yaw_range=(-1.6, 1.6))), "objects.yaw_range"),
    "heavy noise": (
        dict(randomisation={"observation_noise": 0.05}),
        "randomisation.observation_noise",
    ),
    "two steps of latency": (dict(randomisation={"latency": 2}), "randomisation.latency"),
    "a coarser step": (dict(step_size=0.02), "control.step_size"),
}


@SHIPPED
@pytest.mark.parametrize("name", list(REFUSED))
def test_the_shipped_policy_is_refused_naming_each_mismatch(name):
    kwargs, setting = REFUSED[name]
    with pytest.raises(ValueError, match="not trained for this picking env") as refused:
        load_policy("vector", env=PickEnv(**kwargs))
    message = str(refused.value)
    assert setting in message and "\n" not in message, message


@SHIPPED
def test_the_shipped_policy_loads_where_it_was_measured_and_inside_its_ranges():
    card = load_policy("vector").card
    assert card.environment == describe(PickEnv())  # the card says where it was measured
    load_policy("vector", env=gym.make("dqnlib/Pick-v1"))  # wrappers looked through
    only_far = PickTask(TaskSpec(start_weights={"far": 1.0}))  # fewer modes than trained
    load_policy("vector", env=PickEnv(task=only_far))
    narrower = ObjectSpec(yaw_range=(-0.5, 0.5), x_range=(0.40, 0.45))
    load_policy("vector", env=PickEnv(objects=narrower))


@SHIPPED
def test_a_bridge_is_checked_by_the_description_it_declares():
    load_policy("vector", env=SimulatedRobot(PickEnv()).description())
    weak = SimulatedRobot(PickEnv(robot=RobotSpec(grip_force=10.0))).description()
    with pytest.raises(ValueError, match=r"robot\.grip_force"):
        load_policy("vector", env=weak)


def test_a_non_picking_env_is_refused_in_one_line():
    with pytest.raises(ValueError, match="a picking policy needs a PickEnv, got CartPoleEnv"):
        describe(gym.make("CartPole-v1"))


def test_ranges_inside_the_trained_ones_are_accepted_and_wider_ones_named():
    trained = describe(PickEnv(objects=ObjectSpec(mass_range=(0.05, 0.5)),
                               randomisation={"latency": 1, "object_colour": True,
                                              "light_intensity": (0.5, 1.5)}))  # fmt: skip
    inside = describe(PickEnv(objects=ObjectSpec(mass=0.2), randomisation={"latency": 1}))
    assert mismatches(trained, inside) == []
    wider = describe(PickEnv(objects=ObjectSpec(mass_range=(0.05, 0.8)),
                             randomisation={"light_intensity": (0.4, 1.5),
                                            "object_texture": True}))  # fmt: skip
    assert [reason.split(" ")[0] for reason in mismatches(trained, wider)] == [
        "objects.mass",
        "randomisation.light_intensity",
        "randomisation.object_texture",
    ]


def test_an_old_card_without_an_environment_keeps_its_own_checks():
    env = PickEnv()
    card = PolicyCard.for_env(env, name="x", env_id="dqnlib/Pick-v1", trained={}, success={})
    old = dataclasses.replace(card, environment=None)
    assert old.mismatches(env) == [] and old.mismatches(PickEnv(step_size=0.02))
