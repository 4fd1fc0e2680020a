"""The replay of a recurrent network: sequences cut as the config's ``sequence`` section says
(the derived length, overlap and burn-in recorded in it), sampled by the config's sampler."""

from __future__ import annotations

import math
import os
from typing import Any

import gymnasium as gym

from dqnlib.builders.named import build_named
from dqnlib.builders.replay import _route
from dqnlib.config import Config, ConfigError
from dqnlib.replay import Partition
from dqnlib.replay.sequence_partitions import PartitionedSequenceReplay
from dqnlib.replay.sequence_replay import SequenceReplay
from dqnlib.replay.sequences import SequenceLayout, default_layout
from dqnlib.spaces import observation_layout


def max_episode_steps(config: Config) -> int | None:
    """The step limit of the config's env: ``env_kwargs["max_episode_steps"]``, else its
    registration's (None when unbounded or not registered).

    Args:
        config: The run's config.
    """
    given = config.env_kwargs.get("max_episode_steps")
    if given is not None:
        return int(given)
    try:
        return gym.spec(config.env_id).max_episode_steps
    except gym.error.Error:
        return None


def resolve_layout(config: Config) -> SequenceLayout:
    """The sequence layout the config asks for, recorded in ``config.sequence`` (the derived
    numbers written in place of its nulls).

    Args:
        config: The run's config (``sequence`` updated).

    Returns:
        The layout.

    Raises:
        ConfigError: If the layout does not hold together (an overlap not below the length).
    """
    sc = config.sequence
    try:
        layout = default_layout(max_episode_steps(config), sc.length, sc.overlap, sc.burn_in)
    except ValueError as err:
        raise ConfigError(f"sequence: {err}") from None
    sc.length, sc.overlap, sc.burn_in = layout.length, layout.overlap, layout.burn_in
    return layout


def build_sequence_replay(
    config: Config,
    observation_space: gym.Space,
    action_space: gym.Space,
    num_envs: int = 1,
    routes: dict[str, Any] | None = None,
) -> SequenceReplay | PartitionedSequenceReplay:
    """A ``SequenceReplay`` of ``ceil(replay.capacity / length)`` sequences, with the
    config's sampler (seeded as the flat replay's main part) and n-step returns; with
    ``replay.partitions``, a ``PartitionedSequenceReplay`` (each partition's capacity in
    steps too; routed by their routes over each sequence's trained steps).

    Args:
        config: The run's config (``sequence``, ``replay``, ``returns``; the layout recorded).
        observation_space: The env's single observation space.
        action_space: The env's single action space.
        num_envs: The number of envs whose streams arrive.
        routes: Route predicates by partition name, replacing the config's; None: the config's.

    Returns:
        The replay.

    Raises:
        ConfigError: If the config asks for what sequences do not have (frame storage, a
            partition routed by key) or names an unknown sampler or route.
    """
    rc = config.replay
    if rc.frame_storage:
        raise ConfigError(
            "replay.frame_storage: a sequence replay (network.recurrent) stores whole "
            "observations; set it to null or false"
        )
    layout = resolve_layout(config)
    obs = observation_layout(observation_space)
    sequences = math.ceil(rc.capacity / layout.length)
    _check_size(sequences * (layout.steps + 1) * math.prod(obs.shape) * obs.dtype.itemsize)
    sampler = build_named("sampler", rc.sampler, "replay.sampler", seed=config.seed + 100)
    main = SequenceReplay(
        sequences,
        layout,
        obs.shape,
        obs.dtype,
        n_step=config.returns.n_step,
        gamma=config.returns.gamma,
        sampler=sampler,
        action_shape=tuple(action_space.shape),
        num_envs=num_envs,
    )
    if not rc.partitions:
        return main
    parts = []
    for i, part in enumerate(rc.partitions):
        route, _ = _route(config, i, routes or {})
        if route is None:
            raise ConfigError(
                f"replay.partitions[{i}].route: sequences are routed by a route over their "
                "steps (terminated, flag:NAME), not by key"
            )
        spec = build_named("sampler", rc.sampler, "replay.sampler", seed=config.seed + 101 + i)
        size = math.ceil(part.capacity / layout.length)
        parts.append(Partition(part.name, size, part.share, route=route, sampler=spec))
    return PartitionedSequenceReplay(main, parts)


def _check_size(needed: int) -> None:
    """Refuse sequences whose observations alone would not fit in this machine's memory."""
    try:
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return
    if needed > available:
        raise ConfigError(
            f"replay.capacity: its sequences' observations need about {needed / 2**30:,.1f} "
            f"GiB (each sequence keeps burn_in + length + 1 of them), more than this "
            f"machine's {available / 2**30:,.1f} GiB"
        )
