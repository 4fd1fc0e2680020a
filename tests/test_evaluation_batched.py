"""evaluate_batched: several envs at once give the episodes ``evaluate`` would, in order."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from dqnlib.evaluation import evaluate, evaluate_batched


class Countdown(gym.Env):
    """An episode lasts 1 + (a draw in 0..9 from the env's stream) steps; each step pays the
    action taken plus 1, so a return is known from the length and the policy."""

    observation_space = spaces.Box(0.0, 10.0, (1,), np.float32)
    action_space = spaces.Discrete(2, start=3)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.left = 1 + int(self.np_random.integers(10))
        self.lengths.append(self.left)
        return np.array([self.left], np.float32), {}

    def step(self, action):
        self.left -= 1
        return np.array([self.left], np.float32), float(action) + 1.0, self.left == 0, False, {}

    def __init__(self) -> None:
        self.lengths: list[int] = []


def always_second(obs: np.ndarray) -> np.ndarray:
    return np.ones(len(obs), dtype=np.int64)  # index 1 -> action 4 (start=3), paying 5


def test_one_env_gives_what_evaluate_gives() -> None:
    assert evaluate_batched(always_second, [Countdown()], 7, seed=3) == evaluate(
        always_second, Countdown(), 7, seed=3
    )


def test_env_i_plays_episodes_i_plus_k_from_seed_plus_i() -> None:
    envs = [Countdown() for _ in range(3)]
    returns = evaluate_batched(always_second, envs, 8, seed=10)
    # env i's own stream (first reset seed 10 + i) gives episodes i, i + 3, ...
    expected = [0.0] * 8
    for i in range(3):
        own = evaluate(always_second, Countdown(), len(range(i, 8, 3)), seed=10 + i)
        for episode, value in zip(range(i, 8, 3), own, strict=True):
            expected[episode] = value
    assert returns == expected
    firsts = [env.lengths[0] for env in envs]
    assert returns[:3] == [5.0 * length for length in firsts]
    assert [len(e.lengths) for e in envs] == [3, 3, 2]  # no reset past the last episode


def test_fewer_episodes_than_envs_leaves_the_rest_untouched() -> None:
    envs = [Countdown() for _ in range(4)]
    assert len(evaluate_batched(always_second, envs, 2, seed=0)) == 2
    assert [len(e.lengths) for e in envs] == [1, 1, 0, 0]


@pytest.mark.parametrize(
    ("envs", "episodes", "match"),
    [([Countdown()], 0, "episodes"), ([], 3, "envs")],
)
def test_bad_arguments_are_named(envs: list, episodes: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        evaluate_batched(always_second, envs, episodes)


def test_a_policy_with_state_is_refused() -> None:
    class Stateful:
        def __call__(self, obs: np.ndarray) -> np.ndarray:
            return always_second(obs)

        def reset(self) -> None: ...

    with pytest.raises(ValueError, match="without state"):
        evaluate_batched(Stateful(), [Countdown()], 1)
