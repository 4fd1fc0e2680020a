"""Build replay, agent and trainer from a ``Config``: every part by name or as an object.

A part given to ``build_agent`` / ``build_trainer`` as an object (or a factory) reaches the
same place as one named in the config; the optimizer is built after the network. The returned
trainer's ``config`` records what was used: registered names with their args, and parts given
only as objects by their import path (``config.objects``), which the config cannot rebuild.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from threadpoolctl import threadpool_limits
from torch import nn

from dqnlib import registry
from dqnlib.agent import DQNAgent
from dqnlib.build.replay import build_replay, flag_infos
from dqnlib.training.callbacks import Callback, EarlyStopping, EvalCallback
from dqnlib.collector import Collector
from dqnlib.config import Config, ConfigError, NetworkConfig
from dqnlib.training.divergence import DivergenceGuard
from dqnlib.envs.make import EnvError, check_spaces, default_vector, make_env, make_vec_env
from dqnlib.exploration import Exploration
from dqnlib.training.trainer import Learner, ReplayLearner, Trainer
from dqnlib.networks import build_q_network
from dqnlib.build.named import build_named, record_part
from dqnlib.replay import Replay
from dqnlib.run.files import attach_run_dir, check_run_dir
from dqnlib.schedules import Linear
from dqnlib.config.base import PartSpec
from dqnlib.target_update import HardUpdate, PolyakUpdate
from dqnlib.rules.td import TDRule
from dqnlib.update_rule import UpdateRule

__all__ = [
    "EnvError",
    "build_agent",
    "build_learner",
    "build_network",
    "build_replay",
    "build_trainer",
    "check_spaces",
    "default_callbacks",
    "flag_infos",
    "make_env",
    "make_vec_env",
]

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
        ConfigError: If the config names an unknown network or one given only as an object.
    """
    with torch.random.fork_rng(devices=[]):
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
        return build_named("network", nc, "network", observation_space=observation_space,
                           n_actions=n_actions)  # fmt: skip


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
    return registry.build("exploration", "epsilon_greedy", dataclasses.asdict(ec), seed=seed,
                          n_actions=n_actions)  # fmt: skip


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


def build_learner(config: Config, learner: Any = None) -> Learner:
    """The learner: ``learner`` (an object, or a factory ``()``), else the config's.

    Args:
        config: The run's config (``learner``).
        learner: A ``Learner``, a factory with no arguments, or None for the config's.

    Returns:
        The learner.

    Raises:
        ConfigError: If the config names an unknown learner.
    """
    if learner is None:
        return build_named("learner", config.learner, "learner")
    config.learner = record_part(config, "learner", learner)
    return learner if isinstance(learner, Learner) else learner()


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
    learns: bool = True,
    learner: Learner | None = None,
    needs_replay: bool = True,
) -> DQNAgent:
    """A ``DQNAgent`` whose parts follow ``config`` unless given here (objects or factories).

    ``learns=False`` builds an actor: network and exploration only (no replay, optimizer,
    target network or rule). The replay is ``replay``, else the one ``learner`` asks for
    (``replay_for``: PQN's rollout), else the config's. ``config`` is updated to record what
    was used. ``needs_replay=False``: a learner fed batches from elsewhere (``learn(batch)``,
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
        learns: False builds an actor (network and exploration only).
        learner: The learner whose ``replay_for`` may supply the replay; None: none asked.
        needs_replay: False builds no replay when none is given or supplied.

    Returns:
        The agent, with Adam (the config's ``agent.lr``, ``adam_eps`` and ``fused_adam``) and a hard
            or Polyak target updater.

    Raises:
        EnvError: If the spaces are not supported.
        ConfigError: If a part is unknown or does not fit (a non-TD rule or non-replay learner with
            MultiDiscrete actions).
    """
    n_actions = check_spaces(observation_space, action_space)
    ac = config.agent
    q_network = build_network(config, observation_space, n_actions, network)
    torch.manual_seed(config.seed + TORCH_SEED_OFFSET)  # noise, fractions, rollout shuffles
    explorer = build_exploration(config, n_actions, exploration)
    if not learns:
        return DQNAgent(q_network, n_actions, exploration=explorer, device=config.device,
                        learns=False)  # fmt: skip
    if replay is not None:
        config.objects["replay"] = registry.origin(replay)
    elif learner is not None:
        replay = learner.replay_for(observation_space, action_space, num_envs, config.seed + 100)
    if replay is None and needs_replay:
        replay = build_replay(config, observation_space, num_envs, sampler=sampler, routes=routes,
                              action_shape=tuple(action_space.shape))  # fmt: skip
    rule = build_update_rule(config, update_rule)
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
        q_network, n_actions, replay, optimizer=optimizer, update_rule=rule,
        target_updater=updater, exploration=explorer, batch_size=config.replay.batch_size,
        grad_clip_norm=ac.grad_clip_norm, device=config.device,
    )  # fmt: skip
    if ac.lr_end is not None:
        steps = ac.lr_steps if ac.lr_steps is not None else config.train.total_steps
        agent.lr_schedule = Linear(1.0, ac.lr_end / ac.lr, steps)
    return agent


def _check_branching(config: Config, rule: Any, learner: Learner | None) -> None:
    """MultiDiscrete actions: the TD rule (branch-mean targets) with replay learning."""
    if not isinstance(rule, TDRule):
        raise ConfigError(
            f"agent.rule {config.agent.rule.name!r} has no branching form: MultiDiscrete "
            "actions take the 'td' rule (per-branch Double or DQN targets, averaged)"
        )
    if learner is not None and not isinstance(learner, ReplayLearner):
        raise ConfigError(
            f"learner {config.learner.name!r} has no branching form: MultiDiscrete actions "
            "learn from replay"
        )


def default_callbacks(config: Config) -> list[Callback]:
    """Divergence guard, evaluation, early stopping and registered callbacks as configured.

    Args:
        config: The run's config.

    Returns:
        The callbacks, in that order.

    Raises:
        ConfigError: If early stopping counts evaluations but evaluation is off, or a callback name
            is unknown.
    """
    callbacks: list[Callback] = []
    if config.divergence.action != "off":
        callbacks.append(DivergenceGuard(config.agent.gamma, config.divergence))
    if config.eval.every_steps > 0:
        callbacks.append(
            EvalCallback(
                lambda: make_env(config.env_id, **config.env_kwargs),
                config.eval.every_steps,
                config.eval.episodes,
                seed=config.seed + 1_000_000,
                frozen_backoff=config.eval.frozen_backoff,
            )
        )
    es = config.early_stop
    if es.threshold is not None:
        if es.source == "eval" and config.eval.every_steps == 0:
            raise ConfigError(
                "early_stop.source is 'eval' but eval.every_steps is 0 (no evaluation)"
            )
        callbacks.append(EarlyStopping(es.threshold, es.times_in_a_row, es.source, es.action))
    for i, spec in enumerate(config.callbacks):
        callbacks.append(build_named("callback", spec, f"callbacks[{i}]"))
    return callbacks


def build_collector(config: Config, env: gym.vector.VectorEnv, agent: Any, sink: Any) -> Collector:
    """A collector of ``env`` into ``sink`` with the config's n-step, keys, flags and checks.

    Args:
        config: The run's config.
        env: The vector env (autoreset disabled).
        agent: The actor.
        sink: Where transitions go (the agent's replay).

    Returns:
        The collector (seeded with ``config.seed``).
    """
    uses_keys = any(p.route.name == "key" for p in config.replay.partitions)
    return Collector(
        env, agent, sink, n_step=config.replay.n_step, gamma=config.agent.gamma,
        key_info=config.replay.key_info if uses_keys else None, flag_infos=flag_infos(config),
        nonfinite=config.train.nonfinite, seed=config.seed,
    )  # fmt: skip


def apply_cpu_settings(config: Config) -> None:
    """Set torch's and numpy's BLAS thread counts and denormal flushing for this process, as
    ``config`` says.

    Process-wide by nature (they are thread flags of the CPU and of the libraries' pools), so
    they are applied where a process starts training, never inside the agent or replay.

    Args:
        config: The config (``torch_threads``, ``flush_denormal``).
    """
    if config.torch_threads is not None:
        torch.set_num_threads(config.torch_threads)
        threadpool_limits(config.torch_threads, user_api="blas")
    if config.flush_denormal:
        torch.set_flush_denormal(True)


def build_trainer(
    config: Config,
    run_dir: str | Path | None = None,
    *,
    network: Any = None,
    update_rule: Any = None,
    replay: Replay | None = None,
    sampler: Any = None,
    routes: dict[str, Any] | None = None,
    exploration: Any = None,
    learner: Any = None,
    callbacks: Sequence[Callback] = (),
    progress: bool | None = None,
    resuming: bool = False,
) -> Trainer:
    """Everything wired for ``trainer.run()``; logs and checkpoints go to ``run_dir``.

    Parts given here (objects or factories, see ``build_agent``) replace the config's; the
    trainer's ``config`` (a copy, written to ``run_dir/config.json``) records what was used.
    A ``run_dir`` that already holds a run is refused unless ``resuming``. Applies the
    process-wide CPU settings ``config.torch_threads`` and ``config.flush_denormal``.

    Args:
        config: The run's config (copied, not changed).
        run_dir: Where logs, config.json and checkpoints go; None: nowhere.
        network: A module or a factory (see ``build_network``); None: the config's.
        update_rule: A rule or a factory; None: the config's.
        replay: A replay to use as it is; None: the learner's or the config's.
        sampler: A sampler or a factory (see ``build_replay``); None: the config's.
        routes: Route predicates by partition name; None: the config's.
        exploration: An exploration or a factory; None: the config's.
        learner: A learner or a factory; None: the config's.
        callbacks: Extra callbacks, after the configured ones.
        progress: Whether to show a progress bar; None: when stderr is a terminal.
        resuming: Whether ``run_dir`` may hold a run already (to resume it).

    Returns:
        The trainer (a distributed one when ``config.distributed.actors`` > 0).

    Raises:
        ConfigError: If the device is CUDA without CUDA, or a part is unknown or does not fit.
        EnvError: If the environment cannot be made or its spaces are not supported.
        RunDirError: If ``run_dir`` is a file, or holds config.json and not ``resuming``.
        RunFilesError: If it holds log CSVs of an earlier run and not ``resuming``.
    """
    config = copy.deepcopy(config)
    apply_cpu_settings(config)
    if config.agent.lr_end is not None and config.agent.lr_steps is None:  # the record says
        config.agent.lr_steps = config.train.total_steps  # how long the decay ran
    if config.device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"device is {config.device!r} but CUDA is not available here")
    if config.distributed.actors > 0:
        from dqnlib.distributed.trainer import build_distributed_trainer

        given = {"network": network, "update_rule": update_rule, "replay": replay,
                 "sampler": sampler, "routes": routes, "exploration": exploration,
                 "learner": learner}  # fmt: skip
        if run_dir is not None:  # before any Ray process writes there
            check_run_dir(Path(run_dir), resuming=resuming)
        trainer = build_distributed_trainer(config, callbacks, given,
                                            None if run_dir is None else Path(run_dir))  # fmt: skip
        if run_dir is not None:
            try:
                attach_run_dir(trainer, trainer.config, Path(run_dir), resuming=resuming)
            except BaseException:
                trainer.close()
                raise
        return trainer
    if config.train.vector == "auto":  # the record names the backend that ran
        config.train.vector = default_vector(config.env_id, config.train.num_envs)
    env = make_vec_env(config.env_id, config.train.num_envs, vector=config.train.vector,
                       imports=config.imports, **config.env_kwargs)  # fmt: skip
    chosen_learner = build_learner(config, learner)
    agent = build_agent(
        config, env.single_observation_space, env.single_action_space, config.train.num_envs,
        network=network, update_rule=update_rule, replay=replay, sampler=sampler, routes=routes,
        exploration=exploration, learner=chosen_learner,
    )  # fmt: skip
    extra = list(callbacks)
    if extra:
        config.objects["callbacks"] = ", ".join(registry.origin(c) for c in extra)
    trainer = Trainer(
        agent,
        build_collector(config, env, agent, agent.replay),
        config.train,
        callbacks=[*default_callbacks(config), *extra],
        progress=progress,
        learner=chosen_learner,
    )
    trainer.config = config
    if run_dir is not None:
        attach_run_dir(trainer, config, Path(run_dir), resuming=resuming)
    return trainer
