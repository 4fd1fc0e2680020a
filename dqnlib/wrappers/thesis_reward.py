"""The thesis' reward: +1 when the score rises, -1 on a death, 0 otherwise."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym


class ThesisReward(gym.Wrapper):
    """Replace the game reward by its sign of progress, keeping the raw one in ``info``.

    The reward is ``-1.0`` when ``info["life_lost"]`` is true (put it there with
    :class:`~dqnlib.wrappers.LifeLossInfo`, below this wrapper), else ``+1.0`` when the game
    score rose (raw reward > 0), else ``0.0``. A death outranks a score on the same step. The
    game's own reward is kept as ``info["raw_reward"]`` so the real score can still be logged.

    Args:
        env: the env whose reward is replaced.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env and reshape the reward.

        Args:
            action: the env's action.
        """
        obs, raw, terminated, truncated, info = self.env.step(action)
        if "life_lost" not in info:
            raise ValueError(
                "ThesisReward needs info['life_lost']: wrap the env in LifeLossInfo first, "
                "e.g. ThesisReward(LifeLossInfo(env))"
            )
        info["raw_reward"] = float(raw)
        if info["life_lost"]:
            reward = -1.0
        elif float(raw) > 0.0:
            reward = 1.0
        else:
            reward = 0.0
        return obs, reward, terminated, truncated, info
