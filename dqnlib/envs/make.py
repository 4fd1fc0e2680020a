"""Making environments: one env, a vector env that never resets itself, and the space check."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from dqnlib.envs.sync_vector import DirectSyncVectorEnv
from dqnlib.registry.imports import import_user_module
from dqnlib.spaces import MASK_KEY, SpaceError, observation_layout


class EnvError(ValueError):
    """An environment id cannot be made, or its spaces are not supported."""


VECTOR_BACKENDS = ("sync", "async", "envpool")
"""How ``make_vec_env`` runs its envs: in this process, one worker process each, or in
EnvPool's C++ thread pool (the ``envpool`` extra, for the ids it knows)."""

ASYNC_ATARI_FROM = 8
"""``auto`` runs ALE ids in worker processes from this many envs on (where the vector
benchmark, ``benchmarks/results/quick-vector.md``, found async ahead of sync)."""


def default_vector(env_id: str, num_envs: int) -> str:
    """The backend ``vector="auto"`` picks: the faster of ``sync`` and ``async`` in the vector
    benchmark (``benchmarks/results/quick-vector.md``). ``async`` for Atari (``ALE/...``)
    with ``ASYNC_ATARI_FROM`` envs or more; ``sync`` everywhere else (a cheap env pays a
    pipe round trip per env step in async; the benchmark has the figures). ``envpool`` is
    never picked: its ids and preprocessing are its own and its runs do not resume exactly.

    Args:
        env_id: The environment id.
        num_envs: The number of envs.

    Returns:
        "async" or "sync".
    """
    if env_id.startswith("ALE/") and num_envs >= ASYNC_ATARI_FROM:
        return "async"
    return "sync"


def _make_one(env_id: str, **kwargs: Any) -> gym.Env:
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


def _probe(env_id: str, **kwargs: Any) -> bool:
    """Make a throwaway copy and say whether it reports info masks (Discrete actions only:
    ``check_spaces`` refuses the others)."""
    from dqnlib.wrappers.action_mask import reports_info_mask

    env = _make_one(env_id, **kwargs)
    try:
        return isinstance(env.action_space, gym.spaces.Discrete) and reports_info_mask(env)
    finally:
        env.close()


def make_env(env_id: str, *, info_mask: bool | None = None, **kwargs: Any) -> gym.Env:
    """One environment: pixel ids (MinAtar/..., ALE/...) get their standard pipeline,
    ``dqnlib/...`` ids are this library's own, anything else goes to ``gymnasium.make``.

    An env that reports ``info["action_mask"]`` gets ``InfoActionMask`` (the mask becomes an
    observation entry): ``info_mask=None`` finds out on a throwaway copy, True/False says so.

    Args:
        env_id: The environment id.
        info_mask: Whether to wrap in ``InfoActionMask``; None: find out.
        **kwargs: Keyword arguments of the env (``gymnasium.make``'s, or the pixel pipeline's).

    Returns:
        The environment.

    Raises:
        EnvError: If the id names a module, or the env cannot be made (an unknown id, a missing
            extra, a bad keyword).
    """
    from dqnlib.wrappers.action_mask import InfoActionMask

    if info_mask is None:
        info_mask = _probe(env_id, **kwargs)
    env = _make_one(env_id, **kwargs)
    return InfoActionMask(env) if info_mask else env


def _worker_env(imports: Sequence[str], env_id: str, info_mask: bool, **kwargs: Any) -> gym.Env:
    """An async worker's env: the modules the run was told to ``--import`` (they register its
    env ids) are imported in the worker too, since a spawned process starts bare."""
    for name in imports:
        import_user_module(name)
    return make_env(env_id, info_mask=info_mask, **kwargs)


def make_vec_env(
    env_id: str,
    num_envs: int,
    *,
    vector: str = "sync",
    imports: Sequence[str] = (),
    copy_obs: bool = True,
    **kwargs: Any,
) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``make_env(env_id)`` in a vector env that never resets itself:
    ``vector="sync"`` steps them in this process (a ``DirectSyncVectorEnv``: gymnasium's
    ``SyncVectorEnv`` without its per-step stacking), ``"async"`` in one
    worker process each (``AsyncVectorEnv``, workers started with ``spawn``: a forked
    process cannot use its parent's rendering context, and spawn is the same on every OS;
    each worker imports ``imports`` first, the modules given with ``--import``), and
    ``"envpool"`` in EnvPool's thread pool (``EnvPoolVectorEnv``: its own ids only, e.g.
    ``Pong-v5`` with EnvPool's Atari preprocessing; no exact resume); ``"auto"``: the one
    ``default_vector`` picks for the env.

    Args:
        env_id: The environment id.
        num_envs: The number of copies.
        vector: "sync", "async", "envpool" or "auto".
        imports: Modules each async worker imports first (``--import``).
        copy_obs: Whether each step and reset hands out a copy of the observations (gymnasium's
            default); False hands out the env's own buffer, which the next step overwrites
            (a ``Collector`` copies what it keeps, without a deep copy).
        **kwargs: Keyword arguments of every env.

    Returns:
        The vector env, autoreset disabled.

    Raises:
        EnvError: If ``vector`` is unknown, the env cannot be made, an async worker fails to start,
            or EnvPool is missing or lacks the id.
    """
    if vector == "auto":
        vector = default_vector(env_id, num_envs)
    if vector not in VECTOR_BACKENDS:
        raise EnvError(f"vector must be 'auto' or one of {VECTOR_BACKENDS}, got {vector!r}")
    if vector == "envpool":
        return _envpool(env_id, num_envs, **kwargs)
    info_mask = _probe(env_id, **kwargs)  # fails early, with a clear message, on a bad id
    if vector == "async":
        factory = functools.partial(_worker_env, tuple(imports), env_id, info_mask, **kwargs)
        try:
            return gym.vector.AsyncVectorEnv(
                [factory] * num_envs,
                autoreset_mode=gym.vector.AutoresetMode.DISABLED,
                context="spawn",
                copy=copy_obs,
            )
        except (ConnectionError, EOFError) as err:
            raise EnvError(
                f"an async worker could not make {env_id!r} ({err}; its own error is printed "
                "above): a spawned worker imports only the modules named in --import "
                "(config.imports), so register the env in one of those, and it runs the main "
                "script again, so a script must start training under "
                "'if __name__ == \"__main__\":'"
            ) from None
    factory = functools.partial(make_env, env_id, info_mask=info_mask, **kwargs)
    return DirectSyncVectorEnv([factory] * num_envs, copy=copy_obs)


def _envpool(env_id: str, num_envs: int, **kwargs: Any) -> gym.vector.VectorEnv:
    try:
        from dqnlib.envs.envpool_env import EnvPoolVectorEnv, envpool_ids

        known = envpool_ids()
    except ImportError:
        raise EnvError(
            "train.vector='envpool' needs EnvPool: pip install dqnlib[envpool]"
        ) from None
    if env_id not in known:
        raise EnvError(
            f"EnvPool has no env {env_id!r} (it has {len(known)}, e.g. CartPole-v1, "
            "Acrobot-v1, Pong-v5)"
        )
    return EnvPoolVectorEnv(env_id, num_envs, **kwargs)


def check_spaces(observation_space: gym.Space, action_space: gym.Space) -> int | tuple[int, ...]:
    """Return the number of actions (a tuple, one count per dimension, for ``MultiDiscrete``
    actions: action branching); refuse what the DQN family cannot handle.

    Args:
        observation_space: The env's single observation space.
        action_space: The env's single action space.

    Raises:
        EnvError: If the observation space cannot be encoded, the actions are not Discrete or 1-D
            MultiDiscrete, or an action mask does not fit.
    """
    try:
        layout = observation_layout(observation_space)
    except SpaceError as err:
        raise EnvError(str(err)) from None
    if isinstance(action_space, gym.spaces.MultiDiscrete):
        if action_space.nvec.ndim != 1:
            raise EnvError(
                f"action space {action_space}: MultiDiscrete actions need a 1-D nvec (one "
                "branch per dimension)"
            )
        if layout.has_mask:
            raise EnvError(
                f"observation entry {MASK_KEY!r}: action masks apply to Discrete actions, not "
                f"to the branches of {action_space}"
            )
        return tuple(int(n) for n in action_space.nvec)
    if not isinstance(action_space, gym.spaces.Discrete):
        raise EnvError(
            f"action space {action_space} is not supported: the DQN family needs "
            "gymnasium.spaces.Discrete or MultiDiscrete actions (for continuous control "
            "discretise the actions: gymnasium.wrappers.DiscretizeAction(env, bins, "
            "multidiscrete=True) gives one branch per dimension)"
        )
    n_actions = int(action_space.n)
    if layout.has_mask:
        shape = dict(layout.entries)[MASK_KEY].shape
        if tuple(shape) != (n_actions,):
            raise EnvError(
                f"observation entry {MASK_KEY!r} has shape {tuple(shape)}; the action space "
                f"has {n_actions} actions"
            )
    return n_actions
