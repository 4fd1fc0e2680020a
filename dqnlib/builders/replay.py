"""Build the replay a config asks for: one buffer, or the partitioned memory (storage,
sampler and routes per part)."""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from dqnlib.builders.named import build_named, record_part
from dqnlib.config import Config, ConfigError
from dqnlib.replay import Partition, PartitionedReplay, Replay, ReplayBuffer, Sampler
from dqnlib.spaces import observation_layout

__all__ = ["build_replay", "flag_infos"]


def _sampler_factory(config: Config, sampler: Any) -> Callable[[int], Sampler]:
    """One sampler per part, seeded per part: from the object/factory given, or the config."""
    if sampler is None:
        spec = config.replay.sampler
        return lambda seed: build_named("sampler", spec, "replay.sampler", seed=seed)
    config.replay.sampler = record_part(config, "sampler", sampler)
    if callable(sampler) and not isinstance(sampler, Sampler):
        return lambda seed: sampler(seed=seed)
    if config.replay.partitions:
        raise ConfigError("a sampler object serves one part: give a factory (seed -> sampler)")
    return lambda seed: sampler


def _route(config: Config, index: int, routes: dict[str, Any]) -> tuple[Any, Any]:
    """(route predicate, key) of partition ``index``."""
    part = config.replay.partitions[index]
    if part.name in routes:
        part.route = record_part(config, "route", routes[part.name])
        return routes[part.name], None
    if part.route.name == "key":
        return None, part.key
    route = build_named("route", part.route, f"replay.partitions[{index}].route")
    return route, part.key


def flag_infos(config: Config) -> list[str]:
    """Info fields the collector passes as per-step flags: those the ``flag`` routes read and
    ``replay.flag_infos``.

    Args:
        config: The run's config.

    Returns:
        The field names, each once.
    """
    names = [p.route.args.get("name") for p in config.replay.partitions if p.route.name == "flag"]
    return list(dict.fromkeys([*(n for n in names if n), *config.replay.flag_infos]))


def build_replay(
    config: Config,
    observation_space: gym.Space,
    num_envs: int,
    *,
    sampler: Any = None,
    routes: dict[str, Any] | None = None,
    action_shape: tuple[int, ...] = (),
) -> Replay:
    """The replay the config asks for: one buffer, or the partitioned memory.

    ``sampler``: a sampler object (one part) or a factory ``(seed=...) -> Sampler``;
    ``routes``: partition name -> route predicate, overriding the config's routes;
    ``action_shape``: one action's shape (``(D,)`` for MultiDiscrete actions).
    Stacked-frame observations get a ``FrameStorage`` in every part, and Dict observations
    with one frame-stack entry an ``EntryFrameStorage`` (``replay.frame_storage``).

    Args:
        config: The run's config (``replay``, ``returns``, ``seed``); sampler and routes given
            here are recorded in it.
        observation_space: The env's single observation space.
        num_envs: The number of parallel envs.
        sampler: A sampler object (one part only) or a factory ``(seed=...) -> Sampler``; None: the
            config's.
        routes: Route predicates by partition name, replacing the config's; None: the config's.
        action_shape: One action's shape; default ``()`` (Discrete).

    Returns:
        A ``ReplayBuffer``, or a ``PartitionedReplay`` with the config's partitions.

    Raises:
        ConfigError: If a part is unknown, frame storage is asked for observations that are no frame
            stacks, the arrays would not fit in memory, or a sampler object is given with
            partitions.
    """
    from dqnlib.replay.entry_frames import EntryFrameStorage, frame_stack_entry, is_frame_stack
    from dqnlib.replay.frame_storage import FrameStorage

    rc, seed = config.replay, config.seed
    layout = observation_layout(observation_space)
    shape, dtype = layout.shape, layout.dtype
    _check_replay_size(config, shape, dtype)
    entry = frame_stack_entry(dtype)
    stacks = entry is not None if layout.structured else is_frame_stack(shape, dtype)
    frames = stacks if rc.frame_storage is None else rc.frame_storage
    if frames and not (stacks or (len(shape) >= 2 and not layout.structured)):
        raise ConfigError(
            f"replay.frame_storage is true but observations of {observation_space} are not "
            "stacks of frames (stack, *frame_shape), nor a Dict with one such entry"
        )

    def storage(capacity: int) -> FrameStorage | EntryFrameStorage | None:
        if not frames:
            return None
        if layout.structured:
            return EntryFrameStorage(capacity, dtype, entry, action_shape=action_shape)
        return FrameStorage(capacity, shape, dtype, action_shape=action_shape)

    make_sampler = _sampler_factory(config, sampler)
    returns = config.returns
    main = ReplayBuffer(
        rc.capacity, shape, dtype, num_envs=num_envs, n_step=returns.n_step, gamma=returns.gamma,
        sampler=make_sampler(seed + 100), storage=storage(rc.capacity), action_shape=action_shape,
    )  # fmt: skip
    if not rc.partitions:
        return main
    partitions = []
    for i, part in enumerate(rc.partitions):
        route, key = _route(config, i, routes or {})
        partitions.append(
            Partition(part.name, part.capacity, part.share, route=route, key=key,
                      sampler=make_sampler(seed + 101 + i), storage=storage(part.capacity))
        )  # fmt: skip
    return PartitionedReplay(main, partitions, main_key=rc.main_key)


def _check_replay_size(config: Config, shape: tuple[int, ...], dtype: np.dtype) -> None:
    """Refuse a replay whose observation arrays alone would not fit in this machine's memory."""
    rc = config.replay
    capacity = rc.capacity + sum(p.capacity for p in rc.partitions)
    needed = 2 * capacity * math.prod(shape) * dtype.itemsize
    try:
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return
    if needed > available:
        raise ConfigError(
            f"replay.capacity: {capacity:,} transitions of {shape} {dtype} need about "
            f"{needed / 2**30:,.1f} GiB, more than this machine's {available / 2**30:,.1f} GiB"
        )
