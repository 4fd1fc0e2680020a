"""`InfoActionMask`: an env's ``info["action_mask"]`` as an entry of its observation."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from dqnlib.spaces import MASK_KEY


class InfoActionMask(gym.Wrapper):
    """Move ``info["action_mask"]`` (True or 1 = allowed, one per action) into a Dict
    observation: ``{"observation": obs, "action_mask": mask}``, or the mask added to an env's
    own Dict observation. The mask stays in ``info`` too. Replay then keeps the next state's
    mask with each transition, as it keeps any entry (gymnasium's Taxi-v3 reports one).

    Args:
        env: An env with Discrete actions that reports ``info["action_mask"]`` after every reset and
            step.

    Raises:
        ValueError: If the actions are not Discrete or the observation already has an
            ``action_mask`` entry.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, gym.spaces.Discrete):
            raise ValueError(f"InfoActionMask needs Discrete actions, got {env.action_space}")
        self._n = int(env.action_space.n)
        mask_space = gym.spaces.MultiBinary(self._n)
        inner = env.observation_space
        if isinstance(inner, gym.spaces.Dict):
            if MASK_KEY in inner.spaces:
                raise ValueError(f"the observation already has an {MASK_KEY!r} entry")
            self._own_dict = True
            self.observation_space = gym.spaces.Dict({**inner.spaces, MASK_KEY: mask_space})
        else:
            self._own_dict = False
            self.observation_space = gym.spaces.Dict({"observation": inner, MASK_KEY: mask_space})

    def _with_mask(self, obs: Any, info: dict[str, Any]) -> dict[str, Any]:
        if MASK_KEY not in info:
            raise ValueError(
                f"the env reported info[{MASK_KEY!r}] once but not on this step: a masked env "
                "must report it after every reset and step"
            )
        mask = np.asarray(info[MASK_KEY]).astype(np.int8).reshape(-1)
        if mask.shape != (self._n,):
            raise ValueError(f"info[{MASK_KEY!r}] has shape {mask.shape}, expected ({self._n},)")
        if self._own_dict:
            return {**obs, MASK_KEY: mask}
        return {"observation": obs, MASK_KEY: mask}

    def reset(self, **kwargs: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self._with_mask(obs, info), info

    def step(self, action: Any) -> tuple[dict[str, Any], Any, bool, bool, dict[str, Any]]:
        """Step the env and add the step's mask to the observation.

        Args:
            action: The action.

        Returns:
            ``(obs, reward, terminated, truncated, info)`` with the masked observation.

        Raises:
            ValueError: If the info has no mask, or one of the wrong shape.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with_mask(obs, info), reward, terminated, truncated, info


def reports_info_mask(env: gym.Env) -> bool:
    """Whether ``env`` (a throwaway copy: it is reset) reports ``info["action_mask"]`` and does
    not already carry a mask entry in its observation.

    Args:
        env: A throwaway env (it is reset).

    Returns:
        Whether the mask entry should be added.
    """
    space = env.observation_space
    if isinstance(space, gym.spaces.Dict) and MASK_KEY in space.spaces:
        return False
    _, info = env.reset()
    return MASK_KEY in info
