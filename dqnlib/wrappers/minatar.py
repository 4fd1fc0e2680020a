"""The MinAtar pipeline: the raw 10x10xC bool frames plus death flag and thesis reward."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from dqnlib.wrappers.extras import require_module
from dqnlib.wrappers.life_loss import LifeLossInfo
from dqnlib.wrappers.thesis_reward import ThesisReward

MAX_EPISODE_STEPS = 27_000
"""The default cap on a MinAtar episode (a truncation): the ALE's standard 108,000 frames at
its 4 frames an agent step (Machado et al. 2018). MinAtar's games have no cap of their own,
and some never end under a greedy policy (a Seaquest submarine that never dives)."""


def make_minatar_env(
    env_id: str,
    *,
    thesis_reward: bool = True,
    max_episode_steps: int | None = MAX_EPISODE_STEPS,
    **make_kwargs: Any,
) -> gym.Env:
    """Make a MinAtar env (e.g. ``"MinAtar/SpaceInvaders-v1"``) with ``info["life_lost"]``.

    Observations stay ``(10, 10, C)`` bool, as MinAtar gives them (no stacking: MinAtar
    frames already carry motion trails). A MinAtar episode ends by dying, so termination
    sets the life-lost flag. With ``thesis_reward`` the reward is +1/-1/0 and the game's is
    in ``info["raw_reward"]``. ``make_kwargs`` go to ``gym.make`` (e.g. ``sticky_action_prob``).
    Needs the ``minatar`` extra; without it, ImportError names the extra.

    Args:
        env_id: a MinAtar id.
        thesis_reward: whether the reward becomes +1/-1/0 (``ThesisReward``).
        max_episode_steps: the env steps after which an episode is truncated (a
            ``TimeLimit``); None: uncapped, as MinAtar is.
    """
    if not env_id.startswith("MinAtar/"):
        raise ValueError(
            f"env_id must be a MinAtar id such as 'MinAtar/Breakout-v1', got {env_id!r}"
        )
    if env_id not in gym.registry:
        require_module("minatar.gym", "minatar", env_id).register_envs()
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be >= 1 or None, got {max_episode_steps}")
    base = gym.make(env_id, max_episode_steps=max_episode_steps, **make_kwargs)
    env: gym.Env = LifeLossInfo(base, terminated_is_death=True)
    return ThesisReward(env) if thesis_reward else env
