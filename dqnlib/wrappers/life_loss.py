"""Flag the steps on which the agent dies, as ``info["life_lost"]``."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym


class LifeLossInfo(gym.Wrapper):
    """Add ``info["life_lost"]: bool`` to every step (and ``False`` at reset).

    A step counts as a death when ``info["lives"]`` (as ALE reports it) dropped since the last
    step, or, when ``terminated_is_death`` is true, when the episode terminated (MinAtar and
    other games without lives end by dying). Truncation (a time limit) is never a death.
    The loop can hand the flag to the replay as ``flags={"life_lost": ...}`` to route deaths
    to their own partition.

    Args:
        env: the env to watch.
        terminated_is_death: whether a terminated episode counts as a death.
    """

    def __init__(self, env: gym.Env, terminated_is_death: bool = True) -> None:
        if not isinstance(terminated_is_death, bool):
            raise TypeError(
                f"terminated_is_death must be a bool, got {type(terminated_is_death).__name__}"
            )
        super().__init__(env)
        self.terminated_is_death = terminated_is_death
        self._lives: int | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and remember the starting number of lives.

        Args:
            seed: passed to the env's ``reset``.
            options: passed to the env's ``reset``.
        """
        obs, info = self.env.reset(seed=seed, options=options)
        self._lives = _lives_of(info)
        info["life_lost"] = False
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env and set ``info["life_lost"]``.

        Args:
            action: the env's action.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        lives = _lives_of(info)
        fewer_lives = lives is not None and self._lives is not None and lives < self._lives
        self._lives = lives
        info["life_lost"] = bool(fewer_lives or (terminated and self.terminated_is_death))
        return obs, reward, terminated, truncated, info


def _lives_of(info: dict[str, Any]) -> int | None:
    """The number of lives the env reports, or None when it reports none."""
    lives = info.get("lives")
    return None if lives is None else int(lives)
