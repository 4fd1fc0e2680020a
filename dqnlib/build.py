"""Build environments, replay, agent and trainer from a ``Config`` (the layer above the parts)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from dqnlib.agent import DQNAgent
from dqnlib.callbacks import Callback, CheckpointCallback, EarlyStopping, EvalCallback
from dqnlib.checkpoint import CheckpointError, CheckpointManager
from dqnlib.config import Config, ConfigError, config_from_dict
from dqnlib.divergence import DivergenceGuard
from dqnlib.exploration import EpsilonGreedy, RandomEpisodes
from dqnlib.loop import LoopSettings, Trainer
from dqnlib.losses import huber_loss, mse_loss
from dqnlib.networks import build_q_network
from dqnlib.replay import (
    Partition,
    PartitionedReplay,
    PrioritizedSampler,
    ReplayBuffer,
    UniformSampler,
    route_flag,
    route_terminated,
)
from dqnlib.run_log import RunLogger
from dqnlib.schedules import Linear
from dqnlib.target_update import HardUpdate, PolyakUpdate
from dqnlib.targets import DoubleDQNTarget, DQNTarget


class EnvError(ValueError):
    """An environment id cannot be made, or its spaces are not supported."""


def make_env(env_id: str, **kwargs: Any) -> gym.Env:
    """One environment: pixel ids (MinAtar/..., ALE/...) get their standard pipeline,
    ``dqnlib/...`` ids are this library's own, anything else goes to ``gymnasium.make``."""
    from dqnlib.wrappers.pipeline import make_pixel_env, pixel_extra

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


def build_replay(config: Config, observation_space: gym.spaces.Box, num_envs: int) -> Any:
    """The replay the config asks for: one buffer, or the partitioned memory.

    Stacked-frame observations get a ``FrameStorage`` in every part (``replay.frame_storage``).
    """
    from dqnlib.replay.frame_storage import FrameStorage

    rc, seed = config.replay, config.seed
    shape, dtype = tuple(observation_space.shape), np.dtype(observation_space.dtype)
    frames = rc.frame_storage
    if frames is None:
        frames = dtype == np.uint8 and len(shape) >= 3 and shape[0] < min(shape[1:3])
    elif frames and len(shape) < 2:
        raise ConfigError(
            f"replay.frame_storage is true but observations of shape {shape} are not "
            "stacks of frames (stack, *frame_shape)"
        )

    def storage(capacity: int) -> FrameStorage | None:
        return FrameStorage(capacity, shape, dtype) if frames else None

    def sampler(offset: int) -> UniformSampler | PrioritizedSampler:
        if rc.sampler == "uniform":
            return UniformSampler(seed=seed + 100 + offset)
        beta = Linear(rc.beta_start, rc.beta_end, rc.beta_steps)
        return PrioritizedSampler(rc.alpha, beta, rc.priority_eps, seed=seed + 100 + offset)

    main = ReplayBuffer(
        rc.capacity,
        shape,
        dtype,
        num_envs=num_envs,
        n_step=rc.n_step,
        gamma=config.agent.gamma,
        sampler=sampler(0),
        storage=storage(rc.capacity),
    )
    if not rc.partitions:
        return main
    partitions = []
    for i, part in enumerate(rc.partitions, start=1):
        route: Callable[[dict[str, np.ndarray]], np.ndarray] | None = None
        if part.route == "terminated":
            route = route_terminated
        elif part.route.startswith("flag:"):
            route = route_flag(part.route.removeprefix("flag:"))
        partitions.append(
            Partition(
                part.name,
                part.capacity,
                part.share,
                route=route,
                key=part.key if part.route == "key" else None,
                sampler=sampler(i),
                storage=storage(part.capacity),
            )
        )
    return PartitionedReplay(main, partitions, main_key=rc.main_key)


def build_agent(
    config: Config, observation_space: gym.Space, action_space: gym.Space, num_envs: int = 1
) -> DQNAgent:
    """A ``DQNAgent`` whose network, replay, rule, loss and exploration follow ``config``."""
    n_actions = check_spaces(observation_space, action_space)
    nc, ac, ec = config.network, config.agent, config.exploration
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        network = build_q_network(
            observation_space,
            n_actions,
            hidden_sizes=nc.hidden_sizes,
            dueling=nc.dueling,
            dueling_aggregator=nc.dueling_aggregator,
            torso=nc.torso,
            input_scale=nc.input_scale,
        )
    optimizer = torch.optim.Adam(
        network.parameters(), lr=ac.lr, eps=ac.adam_eps, fused=ac.fused_adam or None
    )
    if ac.target_update == "hard":
        updater: HardUpdate | PolyakUpdate = HardUpdate(ac.target_update_period)
    else:
        updater = PolyakUpdate(ac.tau, ac.target_update_period)
    random_episodes = RandomEpisodes(ec.random_episode_every) if ec.random_episode_every else None
    exploration = EpsilonGreedy(
        Linear(ec.eps_start, ec.eps_end, ec.eps_steps), seed=config.seed + 1,
        random_episodes=random_episodes,
    )  # fmt: skip
    return DQNAgent(
        network,
        n_actions,
        build_replay(config, observation_space, num_envs),
        optimizer=optimizer,
        target_rule=DoubleDQNTarget() if ac.target == "double" else DQNTarget(),
        loss_fn=huber_loss if ac.loss == "huber" else mse_loss,
        target_updater=updater,
        exploration=exploration,
        batch_size=config.replay.batch_size,
        grad_clip_norm=ac.grad_clip_norm,
        device=config.device,
    )


def default_callbacks(config: Config) -> list[Callback]:
    """Divergence guard, evaluation and early stopping as the config asks."""
    callbacks: list[Callback] = []
    dc = config.divergence
    if dc.action != "off":
        callbacks.append(
            DivergenceGuard(
                config.agent.gamma,
                action=dc.action,
                margin=dc.margin,
                reward_bound=dc.reward_bound,
                patience=dc.patience,
                lr_factor=dc.lr_factor,
                max_rollbacks=dc.max_rollbacks,
            )
        )
    if config.eval.every_steps > 0:
        callbacks.append(
            EvalCallback(
                lambda: make_env(config.env_id, **config.env_kwargs),
                config.eval.every_steps,
                config.eval.episodes,
                seed=config.seed + 1_000_000,
            )
        )
    es = config.early_stop
    if es.threshold is not None:
        if es.source == "eval" and config.eval.every_steps == 0:
            raise ConfigError(
                "early_stop.source is 'eval' but eval.every_steps is 0 (no evaluation)"
            )
        callbacks.append(EarlyStopping(es.threshold, es.times_in_a_row, es.source, es.action))
    return callbacks


def loop_settings(config: Config) -> LoopSettings:
    """The loop's schedule, plus the info fields the partitions route on."""
    flags = tuple(
        p.route.removeprefix("flag:")
        for p in config.replay.partitions
        if p.route.startswith("flag:")
    )
    uses_keys = any(p.route == "key" for p in config.replay.partitions)
    tc = config.train
    return LoopSettings(
        total_steps=tc.total_steps,
        learning_starts=tc.learning_starts,
        train_every=tc.train_every,
        gradient_steps=tc.gradient_steps,
        log_every_updates=tc.log_every_updates,
        key_info=config.replay.key_info if uses_keys else None,
        flag_infos=flags,
        nonfinite=tc.nonfinite,
    )


class RunDirError(ValueError):
    """A run directory is missing, already used, or holds no usable checkpoint."""


def _network_meta(trainer: Trainer) -> dict[str, Any]:
    space = trainer.env.single_observation_space
    return {
        "env_id": trainer.env.spec.id if trainer.env.spec else None,
        "observation_shape": list(space.shape),
        "observation_dtype": str(space.dtype),
        "n_actions": trainer.agent.n_actions,
        "parameters": {k: list(v.shape) for k, v in trainer.agent.q_network.state_dict().items()},
    }


def check_compatible(saved: dict[str, Any], trainer: Trainer, source: str) -> None:
    """Raise ``RunDirError`` naming the first difference between a checkpoint and ``trainer``."""
    current = _network_meta(trainer)
    for key in ("observation_shape", "observation_dtype", "n_actions"):
        if saved[key] != current[key]:
            raise RunDirError(f"{source}: {key} is {saved[key]} there but {current[key]} here")
    ours, theirs = current["parameters"], saved["parameters"]
    for name in sorted(set(ours) | set(theirs)):
        if ours.get(name) != theirs.get(name):
            raise RunDirError(
                f"{source}: network parameter {name} has shape {theirs.get(name)} there "
                f"but {ours.get(name)} here (a different network architecture)"
            )


def apply_cpu_settings(config: Config) -> None:
    """Set torch's thread count and denormal flushing for this process, as ``config`` says.

    Process-wide by nature (they are thread flags of the CPU and of torch's pool), so they are
    applied where a process starts training, never inside the agent or replay.
    """
    if config.torch_threads is not None:
        torch.set_num_threads(config.torch_threads)
    if config.flush_denormal:
        torch.set_flush_denormal(True)


def build_trainer(
    config: Config,
    run_dir: str | Path | None = None,
    *,
    callbacks: Sequence[Callback] = (),
    progress: bool | None = None,
    resuming: bool = False,
) -> Trainer:
    """Everything wired for ``trainer.run()``; logs and checkpoints go to ``run_dir``.

    A ``run_dir`` that already holds a run is refused unless ``resuming`` (nothing saved is
    overwritten). Applies the process-wide CPU settings: ``config.torch_threads`` (when not
    null) and ``config.flush_denormal`` (when true).
    """
    apply_cpu_settings(config)
    run_path = None if run_dir is None else Path(run_dir)
    if run_path is not None and not resuming and (run_path / "config.json").exists():
        raise RunDirError(
            f"run directory {run_path} already holds a run: resume it with "
            f"`dqnlib train --resume {run_path}` or choose another --run-dir"
        )
    env = make_vec_env(config.env_id, config.train.num_envs, **config.env_kwargs)
    agent = build_agent(
        config, env.single_observation_space, env.single_action_space, config.train.num_envs
    )
    extra: list[Callback] = []
    logger = None
    if run_path is not None:
        logger = RunLogger(run_path)
        if not resuming:
            (run_path / "config.json").write_text(config.to_json())
    trainer = Trainer(
        agent,
        env,
        loop_settings(config),
        callbacks=[*default_callbacks(config), *callbacks],
        logger=logger,
        seed=config.seed,
        progress=progress,
    )
    if run_path is not None and config.checkpoint.every_steps > 0:
        manager = CheckpointManager(run_path / "checkpoints", config.checkpoint.keep)
        extra.append(
            CheckpointCallback(
                manager,
                config.checkpoint.every_steps,
                extra=lambda: {"meta": _network_meta(trainer)},
            )
        )
    trainer.callbacks.extend(extra)
    return trainer


def load_config(run_dir: str | Path) -> Config:
    """The resolved config a run directory was trained with."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise RunDirError(f"{run_dir} is not a dqnlib run directory (no config.json)")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise RunDirError(f"{path} is unreadable: {err}") from None
    return config_from_dict(data)


def resume_trainer(
    run_dir: str | Path,
    *,
    total_steps: int | None = None,
    callbacks: Sequence[Callback] = (),
    progress: bool | None = None,
) -> tuple[Trainer, int]:
    """Rebuild a run from ``run_dir/config.json`` and load its newest intact checkpoint.

    Returns the trainer and the checkpoint's env step. ``total_steps`` extends (or shortens)
    the run. A corrupt newest checkpoint is reported (a warning naming it) and the one before
    it is used; CSV logs are cut back to the checkpoint, so no row is duplicated or lost.
    """
    config = load_config(run_dir)
    if total_steps is not None:
        config.train.total_steps = total_steps
        config.validate()
    trainer = build_trainer(config, run_dir, callbacks=callbacks, progress=progress, resuming=True)
    manager = CheckpointManager(Path(run_dir) / "checkpoints", config.checkpoint.keep)
    try:
        state, step = manager.load_latest()
    except CheckpointError as err:
        raise RunDirError(str(err)) from None
    check_compatible(state["extra"]["meta"], trainer, f"checkpoint of {run_dir}")
    trainer.load_state_dict(state)
    return trainer, step
