"""Making environments: one env, a vector env that never resets itself, and the space check."""

from __future__ import annotations

from typing import Any

import gymnasium as gym


class EnvError(ValueError):
    """An environment id cannot be made, or its spaces are not supported."""


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """One environment: pixel ids (MinAtar/..., ALE/...) get their standard pipeline,
    ``dqnlib/...`` ids are this library's own, anything else goes to ``gymnasium.make``."""
    from dqnlib.wrappers.pipeline import make_pixel_env, pixel_extra

    if ":" in env_id:
        module, _, name = env_id.rpartition(":")
        raise EnvError(
            f"environment id {env_id!r} names a module to import; dqnlib imports only what you "
            f"pass with --import: use --import {module} and the id {name!r}"
        )
    try:
        if pixel_extra(env_id) is not None:
            return make_pixel_env(env_id, **kwargs)
        return gym.make(env_id, **kwargs)
    except (gym.error.Error, ImportError) as err:  # ImportError: an optional extra is missing
        raise EnvError(f"cannot make environment {env_id!r}: {err}") from None
    except TypeError as err:  # a keyword the environment does not take
        message = f"cannot make environment {env_id!r} with env_kwargs {kwargs}: {err}"
        raise EnvError(message) from None


def make_vec_env(env_id: str, num_envs: int, **kwargs: Any) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``make_env(env_id)`` in a sync vector env that never resets itself."""
    make_env(env_id, **kwargs).close()  # fail early, with a clear message, on a bad id
    return gym.vector.SyncVectorEnv(
        [lambda: make_env(env_id, **kwargs)] * num_envs,
        autoreset_mode=gym.vector.AutoresetMode.DISABLED,
    )


def check_spaces(observation_space: gym.Space, action_space: gym.Space) -> int:
    """Return the number of actions; refuse what the DQN family cannot handle."""
    if not isinstance(action_space, gym.spaces.Discrete):
        raise EnvError(
            f"action space {action_space} is not supported: the DQN family needs "
            "gymnasium.spaces.Discrete actions (for continuous control discretise the actions)"
        )
    if not isinstance(observation_space, gym.spaces.Box):
        raise EnvError(
            f"observation space {observation_space} is not supported: use a gymnasium.spaces.Box "
            "of vectors or images (flatten Dict/Tuple spaces with gymnasium's wrappers)"
        )
    return int(action_space.n)
