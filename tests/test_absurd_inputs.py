"""Absurd and outlier rewards, absurd observations (issue 39, cause 9): reported from the
first step, never stopping a run by themselves; no report for a legitimate sparse bonus."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from dqnlib import build_trainer
from dqnlib.collector import NonFiniteError
from dqnlib.presets import resolve_config
from dqnlib.training.divergence import ABSURD, RewardScale


def test_an_absurd_reward_is_reported_at_once_and_kept_out_of_the_scale():
    scale = RewardScale()
    assert scale.add(1e30) == "absurd"  # the very first non-zero reward
    assert scale.count == 0 and scale.scale() == 0.0
    for _ in range(150):
        assert scale.add(1.0) is None
    assert scale.add(1e30) == "absurd" and scale.scale() == pytest.approx(1.0)
    assert scale.add(ABSURD) == "outlier"  # 2**24 itself is not absurd; it is an outlier here


def test_an_outlier_is_ten_thousand_times_the_windows_largest_once_100_are_seen():
    scale = RewardScale(window=200)
    for _ in range(99):
        scale.add(1.0)
    assert scale.add(1e5) is None  # 99 seen before it: too few to judge
    for _ in range(200):  # the window forgets it
        scale.add(1.0)
    assert scale.largest == 1.0
    assert scale.add(10_001.0) == "outlier" and scale.add(9_000.0) is None
    assert scale.largest == 10_001.0


def test_the_windows_largest_follows_what_leaves_it():
    scale, rng = RewardScale(window=50), np.random.default_rng(0)
    values = rng.exponential(size=500)
    for i, value in enumerate(values):
        scale.add(float(value))
        assert scale.largest == values[max(0, i - 49) : i + 1].max()
    restored = RewardScale(window=50)
    restored.load_state_dict(scale.state_dict())
    assert restored.largest == scale.largest


def test_the_picking_arms_unscaled_bonus_is_not_reported():
    pytest.importorskip("mujoco")
    from dqnlib.envs.pick.env import PickEnv
    from dqnlib.envs.pick.scripted import ScriptedPicker
    from dqnlib.envs.pick.task import PickTask, TaskSpec

    env = PickEnv(task=PickTask(TaskSpec(reward_scale=1.0)))  # the thesis' raw +1000
    policy, rng, scale = ScriptedPicker.for_env(env), np.random.default_rng(0), RewardScale()
    reports, bonuses = [], 0
    for episode in range(12):  # the scripted picker, half the episodes with 30 % random steps
        obs, _ = env.reset(seed=episode)
        done, epsilon = False, 0.3 if episode % 2 else 0.0
        while not done:
            random = rng.random() < epsilon
            action = rng.integers(env.action_space.n) if random else policy(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            bonuses += reward > 500
            reports += [reward] if scale.add(abs(reward)) else []
    assert bonuses >= 3 and reports == []


class RewardAt(gym.Wrapper):
    """CartPole whose reward is ``value`` at the given steps of the run."""

    def __init__(self, env, steps, value):
        super().__init__(env)
        self.steps, self.value, self.t = set(steps), value, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, self.value if self.t in self.steps else reward, terminated, truncated, info


def test_an_absurd_reward_at_the_first_step_is_an_event_and_the_run_goes_on(tmp_path):
    gym.register("AbsurdAt-v0", lambda: RewardAt(gym.make("CartPole-v1"), {1, 40}, 1e30))
    config = resolve_config(
        "AbsurdAt-v0", "dqn", steps=300,
        overrides=["eval.every_steps=0", "train.learning_starts=400"],
    )  # fmt: skip
    state = build_trainer(config, tmp_path, progress=False).run()
    assert state.step == 300 and state.stop_reason is None
    events = pd.read_csv(tmp_path / "events.csv")
    absurd = events[events["kind"] == "absurd_reward"]
    assert list(absurd["step"]) == [1, 40] and (absurd["reward"] == 1e30).all()


class ObservationAt(gym.ObservationWrapper):
    """CartPole whose observation entry 2 is ``value`` every ``every`` steps of the run."""

    def __init__(self, env, every, value):
        super().__init__(env)
        self.every, self.value, self.t = every, value, 0

    def observation(self, observation):
        self.t += 1
        if self.t % self.every == 0:
            observation = observation.copy()
            observation[2] = self.value
        return observation


def test_absurd_observations_are_reported_once_with_their_entry_and_kept(tmp_path):
    gym.register("AbsurdObs-v0", lambda: ObservationAt(gym.make("CartPole-v1"), 50, 1e30))
    config = resolve_config(
        "AbsurdObs-v0", "dqn", steps=1000,
        overrides=["eval.every_steps=0", "train.learning_starts=2000"],
    )  # fmt: skip
    state = build_trainer(config, tmp_path, progress=False).run()
    assert state.step == 1000 and state.dropped == 0
    events = pd.read_csv(tmp_path / "events.csv")
    absurd = events[events["kind"] == "absurd_observation"]
    assert len(absurd) == 1, events  # then at most once per 10,000 env steps
    row = absurd.iloc[0]
    assert row["entry"] == "[2]" and row["value"] == pytest.approx(1e30, rel=1e-6)
    assert row["steps_with_one"] == 1


def test_large_observations_that_are_not_absurd_are_not_reported(tmp_path):
    gym.register("LargeObs-v0", lambda: ObservationAt(gym.make("CartPole-v1"), 2, 1e6))
    config = resolve_config(
        "LargeObs-v0", "dqn", steps=300,
        overrides=["eval.every_steps=0", "train.learning_starts=400"],
    )  # fmt: skip
    build_trainer(config, tmp_path, progress=False).run()
    assert not (tmp_path / "events.csv").exists()


def test_a_nonfinite_observation_is_named_by_its_entry():
    gym.register("InfObs-v0", lambda: ObservationAt(gym.make("CartPole-v1"), 7, float("inf")))
    config = resolve_config("InfObs-v0", "dqn", steps=100, overrides=["eval.every_steps=0"])
    with pytest.raises(NonFiniteError, match=r"observation at env step \d+ \(entry \[2\] is inf"):
        build_trainer(config, progress=False).run()
