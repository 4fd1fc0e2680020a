"""Turn an env id into the standard pixel pipeline for its family (MinAtar or ALE)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from dqnlib.wrappers.atari import make_atari_env
from dqnlib.wrappers.minatar import make_minatar_env

_EXTRA_OF_NAMESPACE = {"MinAtar": "minatar", "ALE": "atari"}


def pixel_extra(env_id: str) -> str | None:
    """The dqnlib extra an image env id needs (``"minatar"``, ``"atari"``), None otherwise.

    Args:
        env_id: a gymnasium env id.
    """
    namespace, _, _ = env_id.rpartition("/")
    return _EXTRA_OF_NAMESPACE.get(namespace)


def make_pixel_env(env_id: str, **kwargs: Any) -> gym.Env:
    """Make ``env_id`` with its family's standard pipeline.

    ``MinAtar/...`` -> :func:`make_minatar_env`; ``ALE/...`` -> :func:`make_atari_env`;
    ``kwargs`` go to that builder. Any other id -> ValueError naming the supported families.

    Args:
        env_id: a ``MinAtar/...`` or ``ALE/...`` id.
    """
    extra = pixel_extra(env_id)
    if extra == "minatar":
        return make_minatar_env(env_id, **kwargs)
    if extra == "atari":
        return make_atari_env(env_id, **kwargs)
    raise ValueError(
        f"env_id {env_id!r} is not a pixel env this pipeline knows: "
        f"use a 'MinAtar/<Game>-v1' or 'ALE/<Game>-v5' id"
    )
