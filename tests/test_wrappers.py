"""Tests for dqnlib.wrappers: crop, life-loss flag, thesis reward and the pixel pipelines."""

from __future__ import annotations

import importlib.util
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from dqnlib.wrappers import (
    Crop,
    CropObservation,
    LifeLossInfo,
    ThesisReward,
    make_atari_env,
    make_pixel_env,
    pixel_extra,
)
from dqnlib.wrappers.atari import ale_game_name
from dqnlib.wrappers.extras import require_module

HAS_MINATAR = importlib.util.find_spec("minatar") is not None
HAS_ATARI = all(importlib.util.find_spec(m) is not None for m in ("ale_py", "cv2"))


class ScriptedEnv(gym.Env):
    """Replays fixed rewards, lives and terminations; frames are numbered 0, 1, 2, ..."""

    def __init__(
        self,
        rewards: list[float],
        lives: list[int] | None = None,
        terminated: list[bool] | None = None,
        truncated: list[bool] | None = None,
        shape: tuple[int, ...] = (6, 5, 3),
    ) -> None:
        self.rewards = rewards
        self.lives = lives  # lives[0] at reset, lives[t + 1] after step t
        self.terminated = terminated or [False] * len(rewards)
        self.truncated = truncated or [False] * len(rewards)
        self.observation_space = spaces.Box(0, 255, shape, np.uint8)
        self.action_space = spaces.Discrete(2)
        self.t = 0

    def _info(self) -> dict[str, Any]:
        return {} if self.lives is None else {"lives": self.lives[self.t]}

    def _frame(self) -> np.ndarray:
        size = int(np.prod(self.observation_space.shape))
        return (np.arange(size).reshape(self.observation_space.shape) + self.t).astype(np.uint8)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t = 0
        return self._frame(), self._info()

    def step(self, action: int):
        i = self.t
        self.t += 1
        return (
            self._frame(),
            self.rewards[i],
            self.terminated[i],
            self.truncated[i],
            self._info(),
        )


def run(env: gym.Env, steps: int) -> tuple[list[float], list[dict[str, Any]]]:
    env.reset(seed=0)
    rewards, infos = [], []
    for _ in range(steps):
        _, reward, _, _, info = env.step(0)
        rewards.append(float(reward))
        infos.append(info)
    return rewards, infos


# --- CropObservation -----------------------------------------------------------------------


def test_crop_keeps_the_region_of_a_colour_frame() -> None:
    env = CropObservation(ScriptedEnv([0.0]), top=1, left=2, height=3, width=2)
    obs, _ = env.reset()
    full = np.arange(90).reshape(6, 5, 3).astype(np.uint8)
    np.testing.assert_array_equal(obs, full[1:4, 2:4])
    assert obs.shape == (3, 2, 3) and obs.dtype == np.uint8
    assert env.observation_space.shape == (3, 2, 3)
    assert env.observation_space.contains(obs)
    assert obs.flags["C_CONTIGUOUS"]


def test_crop_of_a_grayscale_frame_after_a_step() -> None:
    env = CropObservation(ScriptedEnv([0.0], shape=(4, 4)), top=0, left=1, height=4, width=3)
    env.reset()
    obs, *_ = env.step(0)
    np.testing.assert_array_equal(obs, (np.arange(16).reshape(4, 4) + 1)[:, 1:])


def test_crop_too_tall_names_the_sizes() -> None:
    with pytest.raises(ValueError, match=r"top=4 \+ height=3 = 7 exceed the frame height 6"):
        CropObservation(ScriptedEnv([0.0]), top=4, left=0, height=3, width=5)


def test_crop_too_wide_names_the_sizes() -> None:
    with pytest.raises(ValueError, match=r"left=1 \+ width=5 = 6 exceed the frame width 5"):
        CropObservation(ScriptedEnv([0.0]), top=0, left=1, height=2, width=5)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"top": -1, "left": 0, "height": 1, "width": 1}, "top"),
        ({"top": 0, "left": 0, "height": 0, "width": 1}, "height"),
        ({"top": 0, "left": 0, "height": 1, "width": 1.5}, "width"),
    ],
)
def test_crop_bad_parameter_is_named(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        CropObservation(ScriptedEnv([0.0]), **kwargs)


def test_crop_needs_an_image_space() -> None:
    env = ScriptedEnv([0.0], shape=(7,))
    with pytest.raises(TypeError, match="2-D or 3-D Box"):
        CropObservation(env, 0, 0, 1, 1)


# --- LifeLossInfo and ThesisReward -----------------------------------------------------------


def test_life_lost_follows_the_lives_counter() -> None:
    env = LifeLossInfo(
        ScriptedEnv(
            [0.0] * 5, lives=[3, 3, 2, 2, 1, 0], terminated=[False, False, False, False, True]
        )
    )
    _, info = env.reset()
    assert info["life_lost"] is False
    _, infos = run(env, 5)
    assert [i["life_lost"] for i in infos] == [False, True, False, True, True]


def test_termination_is_a_death_only_when_asked() -> None:
    script = {"rewards": [0.0, 0.0, 0.0], "terminated": [False, False, True]}
    _, died = run(LifeLossInfo(ScriptedEnv(**script)), 3)
    _, won = run(LifeLossInfo(ScriptedEnv(**script), terminated_is_death=False), 3)
    assert [i["life_lost"] for i in died] == [False, False, True]
    assert [i["life_lost"] for i in won] == [False, False, False]


def test_truncation_is_not_a_death() -> None:
    env = LifeLossInfo(ScriptedEnv([0.0, 0.0], truncated=[False, True]))
    _, infos = run(env, 2)
    assert [i["life_lost"] for i in infos] == [False, False]


def test_life_loss_rejects_a_non_bool_flag() -> None:
    with pytest.raises(TypeError, match="terminated_is_death"):
        LifeLossInfo(ScriptedEnv([0.0]), terminated_is_death=1)  # type: ignore[arg-type]


def test_thesis_reward_values_and_raw_score() -> None:
    env = ThesisReward(
        LifeLossInfo(
            ScriptedEnv(
                [0.0, 44.0, 0.0, 10.0, 0.0, -3.0],
                lives=[2, 2, 2, 1, 0, 0, 0],
                terminated=[False, False, False, False, False, True],
            )
        )
    )
    rewards, infos = run(env, 6)
    # step 2: a life lost; step 3: score and death together -> the death wins; step 5: game over
    assert rewards == [0.0, 1.0, -1.0, -1.0, 0.0, -1.0]
    assert [i["raw_reward"] for i in infos] == [0.0, 44.0, 0.0, 10.0, 0.0, -3.0]


def test_thesis_reward_needs_the_life_lost_flag() -> None:
    env = ThesisReward(ScriptedEnv([1.0]))
    env.reset()
    with pytest.raises(ValueError, match="LifeLossInfo"):
        env.step(0)


# --- pipeline builders -----------------------------------------------------------------------


def test_pixel_extra_by_namespace() -> None:
    assert pixel_extra("MinAtar/Breakout-v1") == "minatar"
    assert pixel_extra("ALE/BeamRider-v5") == "atari"
    assert pixel_extra("CartPole-v1") is None
    assert ale_game_name("ALE/BeamRider-v5") == "BeamRider"
    assert ale_game_name("BeamRiderNoFrameskip-v4") == "BeamRider"


def test_unknown_pixel_env_is_refused() -> None:
    with pytest.raises(ValueError, match="CartPole-v1"):
        make_pixel_env("CartPole-v1")


def test_missing_module_names_the_extra() -> None:
    with pytest.raises(ImportError, match=r"pip install 'dqnlib\[atari\]'"):
        require_module("dqnlib_no_such_module", "atari", "ALE/Pong-v5")


def test_atari_without_ale_py_says_which_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ale_py", None)  # makes `import ale_py` fail
    with pytest.raises(ImportError, match=r"'ALE/BeamRider-v5'.*dqnlib\[atari\]"):
        make_pixel_env("ALE/BeamRider-v5")


def test_minatar_without_minatar_says_which_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "minatar.gym", None)
    with pytest.raises(ImportError, match=r"dqnlib\[minatar\]"):
        make_pixel_env("MinAtar/NotRegisteredYet-v9")


@pytest.mark.skipif(not HAS_MINATAR, reason="needs the minatar extra")
@pytest.mark.parametrize(("env_id", "channels"), [("MinAtar/Breakout-v1", 4)])
def test_minatar_pipeline_flags_the_death(env_id: str, channels: int) -> None:
    env = make_pixel_env(env_id)
    obs, info = env.reset(seed=3)
    assert env.observation_space.shape == (10, 10, channels)
    assert obs.dtype == np.bool_ and obs.shape == (10, 10, channels)
    assert info["life_lost"] is False
    rng = np.random.default_rng(0)
    for _ in range(10_000):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(3)))
        if terminated or truncated:
            break
        assert reward == (1.0 if info["raw_reward"] > 0 else 0.0)
        assert info["life_lost"] is False
    assert terminated and info["life_lost"] and reward == -1.0


@pytest.mark.skipif(not HAS_MINATAR, reason="needs the minatar extra")
def test_minatar_pipeline_can_keep_the_raw_reward() -> None:
    env = make_pixel_env("MinAtar/SpaceInvaders-v1", thesis_reward=False)
    env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert "raw_reward" not in info and "life_lost" in info


@pytest.mark.skipif(not HAS_MINATAR, reason="needs the minatar extra")
def test_minatar_episode_that_never_ends_is_truncated_at_the_cap() -> None:
    # A Seaquest submarine that never leaves the surface never dies: without the cap a greedy
    # evaluation of such a policy never returns.
    from dqnlib.wrappers.minatar import MAX_EPISODE_STEPS

    assert gym.make("MinAtar/Seaquest-v1").spec.max_episode_steps is None  # MinAtar's own
    assert make_pixel_env("MinAtar/Seaquest-v1").spec.max_episode_steps == MAX_EPISODE_STEPS
    env = make_pixel_env("MinAtar/Seaquest-v1", max_episode_steps=300)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(0)  # no-op: stays at the surface
        assert not terminated
        steps += 1
    assert (steps, info["life_lost"]) == (300, False)
    with pytest.raises(ValueError, match="max_episode_steps"):
        make_pixel_env("MinAtar/Seaquest-v1", max_episode_steps=0)


@pytest.mark.skipif(not HAS_ATARI, reason="needs the atari extra (ale-py, opencv)")
def test_beamrider_smoke_through_the_full_pipeline() -> None:
    env = make_pixel_env("ALE/BeamRider-v5")
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == (4, 84, 84)
    assert obs.dtype == np.uint8 and obs.shape == (4, 84, 84)
    assert all((obs[k] == obs[0]).all() for k in range(4))  # padded with the reset frame
    rng = np.random.default_rng(0)
    deaths = 0
    for _ in range(1100):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(9)))
        assert reward in (-1.0, 0.0, 1.0)
        deaths += info["life_lost"]
        if terminated or truncated:
            obs, info = env.reset()
    assert env.observation_space.contains(obs)
    assert deaths >= 1  # BeamRider loses its first life at agent step 993 with these seeds


@pytest.mark.skipif(not HAS_ATARI, reason="needs the atari extra (ale-py, opencv)")
def test_atari_crop_that_does_not_fit_names_the_sizes() -> None:
    with pytest.raises(ValueError, match="frame height 210"):
        make_atari_env("ALE/BeamRider-v5", crop=Crop(top=100, left=0, height=200, width=160))


def test_atari_bad_frame_stack_is_named() -> None:
    with pytest.raises(ValueError, match="frame_stack"):
        make_atari_env("ALE/BeamRider-v5", frame_stack=0)
