"""``build_trainer``: a config (and any parts given as objects) to a trainer, complete.

It picks what the trainer runs over (one process's collector, a dataset for an offline run,
or the actors and shards of a distributed run), builds the parts through ``dqnlib.builders``,
opens the run directory (logger, config.json, checkpoints; model.pt, the plot and
summary.json when a run ends) and hands all of it to the trainer's constructor: nothing is
set on a trainer after it is built, and a run started from Python leaves the files a
command-line run leaves.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from dqnlib import registry
from dqnlib.builders.agent import build_agent
from dqnlib.builders.parts import build_schedule
from dqnlib.builders.running import apply_cpu_settings, build_collector, default_callbacks
from dqnlib.config import Config, ConfigError
from dqnlib.distributed.source import build_distributed_trainer
from dqnlib.envs.make import default_vector, make_vec_env
from dqnlib.offline.source import (
    dataset_source,
    fill_partitions,
    normalized_columns,
    open_dataset,
    open_partition_datasets,
)
from dqnlib.replay import Replay
from dqnlib.run.files import open_run_dir
from dqnlib.run.outputs import finish_run, save_best
from dqnlib.training.hooks import Callback
from dqnlib.training.trainer import Trainer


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
        learner: The update schedule (``UpdateSchedule``) or a factory ``(settings)``; None: the
            config's ``learner``.
        callbacks: Extra callbacks, after the configured ones.
        progress: Whether to show a progress bar; None: when stderr is a terminal.
        resuming: Whether ``run_dir`` may hold a run already (to resume it).

    Returns:
        The trainer: over a collector, or over a distributed run's actors, shards and learner
            when ``config.distributed.actors`` > 0.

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
    directory = None if run_dir is None else Path(run_dir)
    if config.distributed.actors > 0:
        given = {
            "network": network,
            "update_rule": update_rule,
            "replay": replay,
            "sampler": sampler,
            "routes": routes,
            "exploration": exploration,
            "learner": learner,
        }
        return build_distributed_trainer(
            config, callbacks, given, directory, progress=progress, resuming=resuming
        )
    dataset = open_dataset(config)  # an offline run's (None online)
    demonstrations = open_partition_datasets(config)  # replay.partitions[].dataset
    if config.train.vector == "auto":  # the record names the backend that ran
        config.train.vector = default_vector(config.env_id, config.train.num_envs)
    env = make_vec_env(
        config.env_id,
        config.train.num_envs,
        vector=config.train.vector,
        imports=config.imports,
        copy_obs=False,  # the collector copies what it keeps
        **config.env_kwargs,
    )
    schedule = build_schedule(config, learner)
    agent = build_agent(
        config,
        env.single_observation_space,
        env.single_action_space,
        config.train.num_envs,
        network=network,
        update_rule=update_rule,
        replay=replay,
        sampler=sampler,
        routes=routes,
        exploration=exploration,
        learner=schedule,
    )
    extra = list(callbacks)
    if extra:
        config.objects["callbacks"] = ", ".join(registry.origin(c) for c in extra)
    fill_partitions(config, demonstrations, env, agent.replay)
    if dataset is None:
        collector = build_collector(config, env, agent, agent.replay)
    else:  # a dataset is the source: each step one gradient step on it
        collector = dataset_source(config, dataset, env, agent.replay)
    on_best = None if directory is None else functools.partial(save_best, run_dir=directory)
    configured = [*default_callbacks(config, on_best), *extra]
    logger, checkpoints = (
        (None, []) if directory is None else open_run_dir(config, directory, resuming=resuming)
    )
    return Trainer(
        agent,
        collector,
        config.train,
        callbacks=[*configured, *checkpoints],
        logger=logger,
        progress=progress,
        schedule=schedule,
        config=config,
        finish=None if directory is None else functools.partial(finish_run, run_dir=directory),
        eval_columns=normalized_columns(dataset),
    )
