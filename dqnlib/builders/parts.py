"""The parts of an agent, each by name or as an object: the network, the exploration, the
update rule and the update schedule (the optimizer is built after the network, by
``build_agent``)."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import torch
from torch import nn

from dqnlib import registry
from dqnlib.builders.named import build_named, record_part
from dqnlib.config import Config, NetworkConfig
from dqnlib.config.base import ConfigError, PartSpec
from dqnlib.exploration import Exploration
from dqnlib.networks import build_q_network
from dqnlib.training.updates import UpdateSchedule
from dqnlib.update_rule import UpdateRule

MAX_PARAMETERS = 500_000_000
"""The largest network built from a config (parameters and buffers): a bigger one is refused
before any of it is allocated (``load_model`` refuses a record asking for more, too)."""

TORCH_SEED_OFFSET = 3
"""torch's global generator is seeded with ``config.seed + 3`` when an agent is built (the
network's initialisation uses ``config.seed`` itself, the exploration ``+ 1``)."""


def build_network(
    config: Config,
    observation_space: gym.Space,
    n_actions: int | tuple[int, ...],
    network: Any = None,
) -> nn.Module:
    """The Q-network: ``network`` (a module, or a factory ``(observation_space, n_actions)``),
    else the config's (built-in settings or a registered factory), seeded by ``config.seed``.

    Args:
        config: The run's config (``network`` and ``seed`` read; ``network`` rewritten to record a
            given part).
        observation_space: The env's single observation space.
        n_actions: The number of actions, or one count per dimension (MultiDiscrete).
        network: A module, a factory ``(observation_space, n_actions) -> module``, or None for the
            config's.

    Returns:
        The Q-network.

    Raises:
        ConfigError: If the config names an unknown network or one given only as an object, or
            its built-in network would be over ``MAX_PARAMETERS``.
    """
    with torch.random.fork_rng(devices=[]):
        if isinstance(config.network, NetworkConfig):
            _check_size(config.network, observation_space, n_actions)
        torch.manual_seed(config.seed)
        if isinstance(network, nn.Module):
            config.network = record_part(config, "network", network)
            return network
        if network is not None:
            config.network = record_part(config, "network", network)
            return network(observation_space, n_actions)
        nc = config.network
        if isinstance(nc, NetworkConfig):
            return build_q_network(observation_space, n_actions, **dataclasses.asdict(nc))
        return build_named(
            "network", nc, "network", observation_space=observation_space, n_actions=n_actions
        )


def _check_size(
    nc: NetworkConfig, observation_space: gym.Space, n_actions: int | tuple[int, ...]
) -> None:
    """Refuse a built-in network over ``MAX_PARAMETERS``, counted on torch's meta device
    (nothing allocated)."""
    with torch.device("meta"):
        shell = build_q_network(observation_space, n_actions, **dataclasses.asdict(nc))
    size = sum(t.numel() for t in shell.state_dict().values())
    if size > MAX_PARAMETERS:
        raise ConfigError(
            f"network.hidden_sizes {list(nc.hidden_sizes)} (with network.torso {nc.torso!r}) "
            f"gives a network of {size:,} values, more than the {MAX_PARAMETERS:,} allowed"
        )


def build_exploration(
    config: Config, n_actions: int | tuple[int, ...], exploration: Any = None
) -> Exploration:
    """The exploration: ``exploration`` (an object, or a factory ``(seed, n_actions)``), else
    the config's built-in epsilon-greedy or registered exploration.

    Args:
        config: The run's config (``exploration``; seeded with ``seed + 1``).
        n_actions: The number of actions (passed to a factory).
        exploration: An ``Exploration``, a factory ``(seed=..., n_actions=...)``, or None for the
            config's.

    Returns:
        The exploration.

    Raises:
        ConfigError: If the config names an unknown exploration.
    """
    seed = config.seed + 1
    if exploration is not None:
        config.exploration = record_part(config, "exploration", exploration)
        if isinstance(exploration, Exploration):
            return exploration
        return exploration(seed=seed, n_actions=n_actions)
    ec = config.exploration
    if isinstance(ec, PartSpec):
        return build_named("exploration", ec, "exploration", seed=seed, n_actions=n_actions)
    return registry.build(
        "exploration", "epsilon_greedy", dataclasses.asdict(ec), seed=seed, n_actions=n_actions
    )


def build_update_rule(config: Config, update_rule: Any = None) -> UpdateRule:
    """The update rule: ``update_rule`` (an object, or a factory ``()``), else the config's.

    Args:
        config: The run's config (``agent.rule``).
        update_rule: An ``UpdateRule``, a factory with no arguments, or None for the config's.

    Returns:
        The rule.

    Raises:
        ConfigError: If the config names an unknown rule or bad arguments.
    """
    if update_rule is None:
        return build_named("rule", config.agent.rule, "agent.rule")
    config.agent.rule = record_part(config, "rule", update_rule)
    return update_rule if isinstance(update_rule, UpdateRule) else update_rule()


def build_schedule(config: Config, learner: Any = None) -> UpdateSchedule:
    """The update schedule: ``learner`` (an object, or a factory ``(settings)``), else the
    config's ``learner`` (a registered name, given ``settings=config.train``).

    Args:
        config: The run's config (``learner``, ``train``).
        learner: An ``UpdateSchedule``, a factory ``(settings) -> UpdateSchedule``, or None for
            the config's.

    Returns:
        The schedule.

    Raises:
        ConfigError: If the config names an unknown schedule.
    """
    if learner is None:
        return build_named("learner", config.learner, "learner", settings=config.train)
    config.learner = record_part(config, "learner", learner)
    return learner if isinstance(learner, UpdateSchedule) else learner(config.train)
