"""The MinAtar pipeline: the raw 10x10xC bool frames plus death flag and thesis reward."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from dqnlib.wrappers.extras import require_module
from dqnlib.wrappers.life_loss import LifeLossInfo
from dqnlib.wrappers.thesis_reward import ThesisReward


def make_minatar_env(env_id: str, *, thesis_reward: bool = True, **make_kwargs: Any) -> gym.Env:
    """Make a MinAtar env (e.g. ``"MinAtar/SpaceInvaders-v1"``) with ``info["life_lost"]``.

    Observations stay ``(10, 10, C)`` bool, as MinAtar gives them (no stacking: MinAtar
    frames already carry motion trails). A MinAtar episode ends by dying, so termination
    sets the life-lost flag. With ``thesis_reward`` the reward is +1/-1/0 and the game's is
    in ``info["raw_reward"]``. ``make_kwargs`` go to ``gym.make`` (e.g. ``sticky_action_prob``).
    Needs the ``minatar`` extra; without it, ImportError names the extra.

    Args:
        env_id: a MinAtar id.
        thesis_reward: whether the reward becomes +1/-1/0 (``ThesisReward``).
    """
    if not env_id.startswith("MinAtar/"):
        raise ValueError(
            f"env_id must be a MinAtar id such as 'MinAtar/Breakout-v1', got {env_id!r}"
        )
    if env_id not in gym.registry:
        require_module("minatar.gym", "minatar", env_id).register_envs()
    env: gym.Env = LifeLossInfo(gym.make(env_id, **make_kwargs), terminated_is_death=True)
    return ThesisReward(env) if thesis_reward else env
