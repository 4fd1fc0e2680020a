"""Build replay, agent and trainer from a ``Config``: every part by name or as an object.

A part given to ``build_agent`` / ``build_trainer`` as an object (or a factory) reaches the
same place as one named in the config; the optimizer is built after the network. The returned
trainer's ``config`` records what was used: registered names with their args, and parts given
only as objects by their import path (``config.objects``), which the config cannot rebuild.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from threadpoolctl import threadpool_limits
from torch import nn

from dqnlib import registry
from dqnlib.agent import DQNAgent
from dqnlib.callbacks import Callback, EarlyStopping, EvalCallback
from dqnlib.collector import Collector
from dqnlib.config import Config, ConfigError, NetworkConfig
from dqnlib.divergence import DivergenceGuard
from dqnlib.envs.make import EnvError, check_spaces, default_vector, make_env, make_vec_env
from dqnlib.exploration import Exploration
from dqnlib.loop import Learner, ReplayLearner, Trainer
from dqnlib.networks import build_q_network
from dqnlib.replay import Partition, PartitionedReplay, Replay, ReplayBuffer, Sampler
from dqnlib.run_files import attach_run_dir, check_run_dir
from dqnlib.schedules import Linear
from dqnlib.settings import PartSpec
from dqnlib.spaces import observation_layout
from dqnlib.target_update import HardUpdate, PolyakUpdate
from dqnlib.update_rule import TDRule, UpdateRule

__all__ = [
    "EnvError",
    "build_agent",
    "build_learner",
    "build_network",
    "build_replay",
    "build_trainer",
    "check_spaces",
    "default_callbacks",
    "make_env",
    "make_vec_env",
]

TORCH_SEED_OFFSET = 3
"""torch's global generator is seeded with ``config.seed + 3`` when an agent is built (the
network's initialisation uses ``config.seed`` itself, the exploration ``+ 1``)."""

OBJECT = "object:"
"""Prefix of a part name recording an object passed in Python (never registered)."""


def _record(config: Config, kind: str, part: Any) -> PartSpec:
    """The config's record of an injected part: its registered name when it is a registered
    factory, else ``object:<import path>`` (also listed in ``config.objects``)."""
    for name in registry.names(kind):
        if registry.lookup(kind, name) is part:
            return PartSpec(name)
    path = registry.origin(part)
    config.objects[kind] = path
    return PartSpec(OBJECT + path)


def _named(kind: str, spec: PartSpec, key: str, **context: Any) -> Any:
    if spec.name.startswith(OBJECT):
        raise ConfigError(
            f"{key} was a Python object ({spec.name.removeprefix(OBJECT)}) passed to "
            "build_trainer: a config cannot rebuild it; register a factory with "
            f"dqnlib.register({kind!r}, NAME, factory) and name it in the config"
        )
    try:
        return registry.build(kind, spec.name, spec.args, **context)
    except registry.RegistryError as err:
        raise ConfigError(f"{key}: {err}") from None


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
            config.network = _record(config, "network", network)
            return network
        if network is not None:
            config.network = _record(config, "network", network)
            return network(observation_space, n_actions)
        nc = config.network
        if isinstance(nc, NetworkConfig):
            return build_q_network(observation_space, n_actions, **dataclasses.asdict(nc))
        return _named("network", nc, "network", observation_space=observation_space,
                      n_actions=n_actions)  # fmt: skip


def _sampler_factory(config: Config, sampler: Any) -> Callable[[int], Sampler]:
    """One sampler per part, seeded per part: from the object/factory given, or the config."""
    if sampler is None:
        spec = config.replay.sampler
        return lambda seed: _named("sampler", spec, "replay.sampler", seed=seed)
    config.replay.sampler = _record(config, "sampler", sampler)
    if callable(sampler) and not isinstance(sampler, Sampler):
        return lambda seed: sampler(seed=seed)
    if config.replay.partitions:
        raise ConfigError("a sampler object serves one part: give a factory (seed -> sampler)")
    return lambda seed: sampler


def _route(config: Config, index: int, routes: dict[str, Any]) -> tuple[Any, Any]:
    """(route predicate, key) of partition ``index``."""
    part = config.replay.partitions[index]
    if part.name in routes:
        part.route = _record(config, "route", routes[part.name])
        return routes[part.name], None
    if part.route.name == "key":
        return None, part.key
    route = _named("route", part.route, f"replay.partitions[{index}].route")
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
        config: The run's config (``replay``, ``agent.gamma``, ``seed``); sampler and routes given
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
    main = ReplayBuffer(
        rc.capacity, shape, dtype, num_envs=num_envs, n_step=rc.n_step, gamma=config.agent.gamma,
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
        config.exploration = _record(config, "exploration", exploration)
        if isinstance(exploration, Exploration):
            return exploration
        return exploration(seed=seed, n_actions=n_actions)
    ec = config.exploration
    if isinstance(ec, PartSpec):
        return _named("exploration", ec, "exploration", seed=seed, n_actions=n_actions)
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
        return _named("rule", config.agent.rule, "agent.rule")
    config.agent.rule = _record(config, "rule", update_rule)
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
        return _named("learner", config.learner, "learner")
    config.learner = _record(config, "learner", learner)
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
        callbacks.append(_named("callback", spec, f"callbacks[{i}]"))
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
