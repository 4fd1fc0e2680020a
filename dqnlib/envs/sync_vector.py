"""`DirectSyncVectorEnv`: gymnasium's `SyncVectorEnv` whose step writes each env's results
straight into the batch."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import iterate


class DirectSyncVectorEnv(gym.vector.SyncVectorEnv):
    """A ``SyncVectorEnv`` with autoreset disabled whose ``step`` writes each env's
    observation into the batch as it comes (a ``Box`` observation space), where gymnasium's
    gathers them in a list and stacks them, and which merges an env's info only when it has
    one. The results are those of ``SyncVectorEnv.step``, with its checks (stepping an env
    whose episode ended and was not reset is refused); reset, attributes and closing are
    gymnasium's. Other observation spaces step as gymnasium's does.

    Args:
        env_fns: Functions that make the envs.
        copy: Whether ``step`` and ``reset`` hand out a copy of the observations; False
            hands out the batch buffer itself, which the next step overwrites.
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], *, copy: bool = True) -> None:
        super().__init__(env_fns, copy=copy, autoreset_mode=gym.vector.AutoresetMode.DISABLED)
        self._direct = isinstance(self.single_observation_space, gym.spaces.Box) and isinstance(
            self._observations, np.ndarray
        )

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Step every env with its action.

        Args:
            actions: The batch of actions, one per env.

        Returns:
            Observations, rewards, terminations, truncations and the merged infos, as
                ``SyncVectorEnv.step`` returns them.
        """
        if not self._direct:
            return super().step(actions)
        batch, finished = self._observations, self._autoreset_envs
        rewards, terminations, truncations = self._rewards, self._terminations, self._truncations
        each = actions if isinstance(actions, np.ndarray) else iterate(self.action_space, actions)
        infos: dict[str, Any] = {}
        for i, (env, action) in enumerate(zip(self.envs, each, strict=True)):
            assert not finished[i], f"env {i} stepped after its episode ended without a reset"
            obs, rewards[i], terminations[i], truncations[i], info = env.step(action)
            batch[i] = self._env_obs[i] = obs  # reset's batch reads _env_obs of the others
            if info:
                infos = self._add_info(infos, info, i)
        np.logical_or(terminations, truncations, out=finished)
        return (
            deepcopy(batch) if self.copy else batch,
            rewards.copy(),
            terminations.copy(),
            truncations.copy(),
            infos,
        )
