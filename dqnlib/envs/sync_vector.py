"""`DirectSyncVectorEnv`: gymnasium's `SyncVectorEnv` whose step writes each env's results
straight into the batch."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import iterate

_INT64 = np.dtype(np.int64)


class _Int64Discrete(gym.spaces.Discrete):
    """gymnasium's ``Discrete`` whose ``contains`` answers an ``np.int64`` scalar (what
    ``DirectSyncVectorEnv.step`` hands each env, which checks it every step) of an int64 space
    by its range alone, without numpy's dtype machinery (``issubdtype``, ``can_cast``): the
    same answer, a fraction of the cost. Anything else is gymnasium's check."""

    def contains(self, x: Any) -> bool:
        """Whether ``x`` is an action of the space (``Discrete.contains``).

        Args:
            x: The value.

        Returns:
            True if it is one.
        """
        if type(x) is np.int64 and self.dtype is _INT64:
            return int(self.start) <= int(x) < int(self.start) + int(self.n)
        return super().contains(x)


class DirectSyncVectorEnv(gym.vector.SyncVectorEnv):
    """A ``SyncVectorEnv`` with autoreset disabled whose ``step`` writes each env's
    observation into the batch as it comes (a ``Box`` observation space), where gymnasium's
    gathers them in a list and stacks them, and which merges an env's info only when it has
    one. The results are those of ``SyncVectorEnv.step``, with its checks (stepping an env
    whose episode ended and was not reset is refused). A reset of some envs (``options`` of
    just a valid ``reset_mask``, no seed) writes their observations into the batch in the same
    way; any other reset, attributes and closing are gymnasium's. Other observation spaces step
    and reset as gymnasium's do. An env's own action space that is exactly a ``Discrete`` of
    int64 becomes an ``_Int64Discrete`` (the same object: its values and random state kept),
    whose ``contains`` is cheaper on the actions handed in.

    Args:
        env_fns: Functions that make the envs.
        copy: Whether ``step`` and ``reset`` hand out a copy of the observations; False
            hands out the batch buffer itself, which the next step overwrites.
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], *, copy: bool = True) -> None:
        super().__init__(env_fns, copy=copy, autoreset_mode=gym.vector.AutoresetMode.DISABLED)
        for env in self.envs:
            space = env.unwrapped.action_space
            if type(space) is gym.spaces.Discrete and space.dtype is _INT64:
                space.__class__ = _Int64Discrete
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

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the envs (those of ``options["reset_mask"]``, when given).

        Args:
            seed: The seeds, as ``SyncVectorEnv.reset`` takes them.
            options: The envs' reset options; ``reset_mask`` picks the envs reset.

        Returns:
            Observations and the merged infos, as ``SyncVectorEnv.reset`` returns them.
        """
        mask = None if options is None or len(options) != 1 else options.get("reset_mask")
        if not (
            self._direct
            and seed is None
            and type(mask) is np.ndarray
            and mask.dtype == np.bool_
            and mask.shape == (self.num_envs,)
            and np.count_nonzero(mask)
        ):  # gymnasium's reset, with its checks and messages
            return super().reset(seed=seed, options=options)
        del options["reset_mask"]  # as gymnasium's: the envs get the options without it
        self._terminations[mask] = self._truncations[mask] = self._autoreset_envs[mask] = False
        batch, infos = self._observations, {}
        for i in np.flatnonzero(mask).tolist():
            obs, info = self.envs[i].reset(seed=None, options=options)
            batch[i] = self._env_obs[i] = obs
            infos = self._add_info(infos, info, i)
        return deepcopy(batch) if self.copy else batch, infos
