"""`EnvPoolVectorEnv`: EnvPool's C++ envs behind gymnasium's vector API, never resetting
themselves (the collector's contract)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


def envpool_ids() -> list[str]:
    """The task ids the installed EnvPool knows (the ``envpool`` extra)."""
    import envpool

    return list(envpool.list_all_envs())


class EnvPoolVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` EnvPool envs of ``task_id`` (CartPole-v1, Acrobot-v1, Atari ids such as
    Pong-v5 with EnvPool's own C++ preprocessing, ...), stepped in EnvPool's thread pool.

    EnvPool resets a finished env on the step after its end; here the collector resets it
    first, by ``reset(options={"reset_mask": mask})``, which resets only those envs, so every
    step is a real step, as with ``AutoresetMode.DISABLED``. EnvPool takes its seed when the
    pool is made: a ``reset(seed=s)`` with another seed rebuilds the pool with seed ``s``
    (env i gets EnvPool's stream for ``s + i``). Its envs' random state cannot be read back,
    so a run resumed from a checkpoint continues with fresh episodes, not the same ones.
    ``kwargs`` go to ``envpool.make``.

    Args:
        task_id: EnvPool's id of the task.
        num_envs: how many envs the pool steps.
        seed: the pool's seed.
    """

    def __init__(self, task_id: str, num_envs: int, seed: int = 0, **kwargs: Any) -> None:
        self.task_id, self.num_envs, self._kwargs = task_id, int(num_envs), dict(kwargs)
        self._seed = int(seed)
        self._pool = self._new_pool(self._seed)
        self.single_observation_space = self._pool.observation_space
        self.single_action_space = self._pool.action_space
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": gym.vector.AutoresetMode.DISABLED}
        self._obs: np.ndarray | None = None

    def _new_pool(self, seed: int) -> Any:
        import envpool

        return envpool.make(
            self.task_id, env_type="gymnasium", num_envs=self.num_envs, seed=seed, **self._kwargs
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (``seed``: the pool's seed), or those of ``options["reset_mask"]``.

        Args:
            seed: the pool's seed (another one rebuilds the pool); None keeps it.
            options: ``{"reset_mask": bool array}`` resets only those envs.
        """
        mask = None if options is None else options.get("reset_mask")
        if mask is not None and self._obs is not None:
            ids = np.flatnonzero(np.asarray(mask, dtype=bool))
            if not len(ids):
                raise ValueError("reset_mask must contain at least one True value")
            obs, _ = self._pool.reset(ids)
            self._obs = self._obs.copy()  # the array handed out last stays as it was
            self._obs[ids] = obs
            return self._obs, {}
        if seed is not None and int(seed) != self._seed:
            self._pool.close()
            self._seed = int(seed)
            self._pool = self._new_pool(self._seed)
        obs, _ = self._pool.reset()
        self._obs = np.array(obs)  # EnvPool may reuse its output buffer
        return self._obs, {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env (a finished env must be reset first).

        Args:
            actions: one action per env.
        """
        obs, reward, terminated, truncated, _ = self._pool.step(np.asarray(actions))
        self._obs = np.array(obs)  # EnvPool may reuse its output buffer
        return self._obs, reward, terminated, truncated, {}

    def close_extras(self, **kwargs: Any) -> None:
        self._pool.close()
