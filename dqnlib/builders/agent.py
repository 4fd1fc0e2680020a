"""The agent from a config: network, exploration, rule, replay, optimizer and target updater."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch
from torch import nn

from dqnlib import registry
from dqnlib.agents import DQNAgent, QActor
from dqnlib.builders.parts import (
    TORCH_SEED_OFFSET,
    build_exploration,
    build_network,
    build_update_rule,
)
from dqnlib.builders.replay import build_replay
from dqnlib.builders.sequence import build_sequence_replay
from dqnlib.config import Config, ConfigError
from dqnlib.envs.make import check_spaces
from dqnlib.exploration import Exploration
from dqnlib.networks.recurrent import is_recurrent
from dqnlib.replay import Replay
from dqnlib.rules.sequence import SequenceRule
from dqnlib.schedules import Linear
from dqnlib.target_update import HardUpdate, PolyakUpdate
from dqnlib.training.updates import UpdateSchedule
from dqnlib.update_rule import supports_branching


def build_agent(
    config: Config,
    observation_space: gym.Space,
    action_space: gym.Space,
    num_envs: int = 1,
    *,
    network: Any = None,
    update_rule: Any = None,
    replay: Replay | None = None,
    sampler: Any = None,
    routes: dict[str, Any] | None = None,
    exploration: Any = None,
    learner: UpdateSchedule | None = None,
    needs_replay: bool = True,
) -> DQNAgent:
    """A ``DQNAgent`` whose parts follow ``config`` unless given here (objects or factories).

    An agent that only acts is ``build_actor``'s. The replay is ``replay``, else the one
    ``learner`` asks for
    (``replay_for``: PQN's rollout), else the config's. ``config`` is updated to record what
    was used. A recurrent network (``network.recurrent``) gets a ``SequenceReplay`` and its
    rule unrolled over sequences (``SequenceRule``, as the ``sequence`` section says).
    ``needs_replay=False``: a learner fed batches from elsewhere (``learn(batch)``,
    the replay shards of ``dqnlib.distributed``) gets no replay. Seeds torch's global
    generator with ``config.seed + TORCH_SEED_OFFSET``: what
    draws from it while training (noisy layers, IQN's fractions, PQN's minibatch shuffles)
    then follows the seed in any process, and the agent's checkpoints save it.

    Args:
        config: The run's config (updated to record the parts used).
        observation_space: The env's single observation space.
        action_space: The env's single action space (Discrete or MultiDiscrete).
        num_envs: The number of parallel envs (the replay's n-step windows).
        network: A module or a factory (see ``build_network``); None: the config's.
        update_rule: A rule or a factory (see ``build_update_rule``); None: the config's.
        replay: A replay to use as it is; None: the learner's or the config's.
        sampler: A sampler or a factory (see ``build_replay``); None: the config's.
        routes: Route predicates by partition name; None: the config's.
        exploration: An exploration or a factory (see ``build_exploration``); None: the config's.
        learner: The update schedule whose ``replay_for`` may supply the replay; None: none
            asked.
        needs_replay: False builds no replay when none is given or supplied.

    Returns:
        The agent, with Adam (the config's ``agent.lr``, ``adam_eps`` and ``fused_adam``) and a hard
            or Polyak target updater.

    Raises:
        EnvError: If the spaces are not supported.
        ConfigError: If a part is unknown or does not fit (a non-TD rule or non-replay learner with
            MultiDiscrete actions).
    """
    ac = config.agent
    n_actions, q_network, explorer = _acting_parts(
        config, observation_space, action_space, network, exploration
    )
    if replay is not None:
        config.objects["replay"] = registry.origin(replay)
    elif learner is not None:
        replay = learner.replay_for(observation_space, action_space, num_envs, config.seed + 100)
    recurrent = is_recurrent(q_network)
    if replay is None and needs_replay and recurrent:
        replay = build_sequence_replay(
            config, observation_space, action_space, num_envs, routes=routes
        )
    if replay is None and needs_replay:
        replay = build_replay(
            config,
            observation_space,
            sampler=sampler,
            routes=routes,
            action_shape=tuple(action_space.shape),
        )
    rule = build_update_rule(config, update_rule)
    if recurrent and not isinstance(rule, SequenceRule):
        sc = config.sequence
        rule = SequenceRule(rule, sc.priority_eta, sc.initial_state)
    if isinstance(n_actions, tuple):
        _check_branching(config, rule, learner)
    optimizer = torch.optim.Adam(
        q_network.parameters(), lr=ac.lr, eps=ac.adam_eps, fused=ac.fused_adam or None
    )
    if ac.target_update == "hard":
        updater: HardUpdate | PolyakUpdate = HardUpdate(ac.target_update_period)
    else:
        updater = PolyakUpdate(ac.tau, ac.target_update_period)
    agent = DQNAgent(
        q_network,
        n_actions,
        replay,
        optimizer=optimizer,
        update_rule=rule,
        target_updater=updater,
        exploration=explorer,
        batch_size=config.train.batch_size,
        grad_clip_norm=ac.grad_clip_norm,
        device=config.device,
    )
    if ac.lr_end is not None:
        steps = ac.lr_steps if ac.lr_steps is not None else config.train.total_steps
        agent.lr_schedule = Linear(1.0, ac.lr_end / ac.lr, steps)
    return agent


def build_actor(
    config: Config,
    observation_space: gym.Space,
    action_space: gym.Space,
    *,
    network: Any = None,
    exploration: Any = None,
) -> QActor:
    """A ``QActor`` (network and exploration only) whose parts follow ``config`` unless given;
    seeded as ``build_agent`` seeds them, so an actor and an agent of one config start alike.

    Args:
        config: The run's config (updated to record the parts used).
        observation_space: The env's single observation space.
        action_space: The env's single action space (Discrete or MultiDiscrete).
        network: A module or a factory (see ``build_network``); None: the config's.
        exploration: An exploration or a factory (see ``build_exploration``); None: the config's.

    Returns:
        The actor.

    Raises:
        EnvError: If the spaces are not supported.
        ConfigError: If a part is unknown.
    """
    n_actions, q_network, explorer = _acting_parts(
        config, observation_space, action_space, network, exploration
    )
    return QActor(q_network, n_actions, exploration=explorer, device=config.device)


def _acting_parts(
    config: Config,
    observation_space: gym.Space,
    action_space: gym.Space,
    network: Any,
    exploration: Any,
) -> tuple[int | tuple[int, ...], nn.Module, Exploration]:
    """The action count, the network and the exploration, seeded in this order (then torch's
    generator with ``config.seed + TORCH_SEED_OFFSET``: noise, fractions, rollout shuffles)."""
    n_actions = check_spaces(observation_space, action_space)
    q_network = build_network(config, observation_space, n_actions, network)
    torch.manual_seed(config.seed + TORCH_SEED_OFFSET)
    return n_actions, q_network, build_exploration(config, n_actions, exploration)


def _check_branching(config: Config, rule: Any, learner: UpdateSchedule | None) -> None:
    """MultiDiscrete actions: a rule and a learner that declare ``branching``."""
    if not supports_branching(rule):
        raise ConfigError(
            f"agent.rule {config.agent.rule.name!r} has no branching form (its rule does not "
            "declare branching = True): MultiDiscrete actions take the 'td' rule (per-branch "
            "Double or DQN targets, averaged) or a rule of your own that declares it"
        )
    if learner is not None and not supports_branching(learner):
        raise ConfigError(
            f"learner {config.learner.name!r} has no branching form: MultiDiscrete actions "
            "learn from replay"
        )
