"""The trainer of a distributed run: the same callbacks (evaluation, early stopping with the
freeze rule, the divergence guard, checkpoints), CSV logs and ``--resume`` as a
single-process run, over actors, shards and a learner."""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from dqnlib import registry
from dqnlib.builders.running import default_callbacks
from dqnlib.config import Config, ConfigError
from dqnlib.distributed.sync import SyncRun, build_sync_run
from dqnlib.distributed.throughput import ThroughputLog
from dqnlib.run.files import check_run_dir, open_run_dir
from dqnlib.run.log import RunLogger
from dqnlib.training.callbacks import Callback, TrainerCallback
from dqnlib.training.trainer import STATE_VERSION, TrainConfig, TrainerRecords, TrainState

if TYPE_CHECKING:
    from dqnlib.distributed.ray_run import RayRun


class DistributedTrainer(TrainerRecords):
    """Runs ``run`` (actors, shards, learner) for ``settings.total_steps`` env steps.

    Each round of the run is one "step" for the callbacks (``on_step``), its finished
    episodes are numbered in the order they arrive (episodes.csv gains ``actor`` and
    ``weights_version``), every ``log_every_updates``-th update is logged, and a callback
    that freezes learning stops the learner while the actors keep playing.

    Args:
        run: The run's parts: a ``SyncRun`` or a ``RayRun``.
        settings: The ``train`` section (``total_steps``, ``learning_starts``,
            ``log_every_updates``, ...).
        callbacks: The callbacks, called in order.
        logger: Where the CSV logs go; None: no logs.
        throughput_every_s: Seconds between two rows of throughput.csv; 0: none.
        config: The resolved ``Config`` the run follows; None for one put together by hand.
    """

    def __init__(
        self,
        run: SyncRun | RayRun,
        settings: TrainConfig,
        *,
        callbacks: Sequence[TrainerCallback] = (),
        logger: RunLogger | None = None,
        throughput_every_s: float = 0.0,
        config: Config | None = None,
    ) -> None:
        self.run_parts = run
        self.agent = run.learner.agent
        self.collector = run  # what callbacks read: num_envs, at_episode_boundary, env
        self.throughput = ThroughputLog(throughput_every_s)
        self.settings = settings
        self.callbacks = list(callbacks)
        self.logger = logger
        self.state = TrainState(next_update_step=max(settings.learning_starts, 1))
        self.last_stats = None
        self.last_max_abs_reward = 0.0
        self.config = config

    @property
    def env(self) -> gym.vector.VectorEnv:
        """The first actor's vector env (its spaces are every actor's)."""
        return self.collector.env

    def run(self) -> TrainState:
        """Train until ``total_steps`` env steps or a callback stops the run."""
        state, run = self.state, self.run_parts
        for callback in self.callbacks:
            callback.on_training_start(self)
        clock = time.perf_counter()
        self.throughput.start(run)
        while state.step < self.settings.total_steps and not state.stop:
            run.learning = state.learning
            episodes, stats = run.step(self.settings.log_every_updates)
            events = run.take_events()
            for kind, fields in events:
                self.record_event(kind, **fields)
            if events and self.logger is not None:
                self.logger.flush()  # an actor's loss is on the disk at once
            for row in self.throughput.rows(run):
                self._log("throughput", row)
            state.step = run.progress.env_steps
            self.last_max_abs_reward = run.max_abs_reward
            state.max_abs_reward = max(state.max_abs_reward, run.max_abs_reward)
            for stat in stats:
                self.record_update(stat)
            for record in episodes:
                numbered = dataclasses.replace(record, episode=state.episodes, step=state.step)
                self._episode_end(numbered)
            state.train_seconds += time.perf_counter() - clock
            for callback in self.callbacks:
                callback.on_step(self)
            clock = time.perf_counter()
        state.train_seconds += time.perf_counter() - clock
        for row in self.throughput.rows(run, final=True):
            self._log("throughput", row)
        for callback in self.callbacks:
            callback.on_training_end(self)
        if self.logger is not None:
            self.logger.flush()
        return state

    def _log(self, table: str, row: dict[str, Any]) -> None:
        if self.logger is not None:
            self.logger.log(table, {"step": self.state.step, **row})

    def close(self) -> None:
        """Stop the run's actors and shards (on Ray: their processes, and a local Ray)."""
        self.run_parts.close()

    def state_dict(self) -> dict[str, Any]:
        """The learner (networks, optimizer, its sampling generator), every shard's replay,
        every actor's collector and exploration, the counters, callbacks and log positions."""
        if self.logger is not None:
            self.logger.flush()
        run = self.run_parts
        return {
            "version": STATE_VERSION,
            "distributed": True,
            "learner": run.learner.state_dict(),
            **run.parts_state(),
            "progress": run.progress.state_dict(),
            "state": dataclasses.asdict(self.state),
            "callbacks": [callback.state_dict() for callback in self.callbacks],
            "logger": None if self.logger is None else self.logger.state_dict(),
        }

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()``: the next ``run()`` continues the run (an actor caught
        mid-episode starts that env anew, the episode cut as a truncation).

        Args:
            saved: What ``state_dict()`` returned (a checkpoint's trainer state).

        Raises:
            ValueError: If ``saved`` is of a single-process run, of other numbers of actors or
                shards, of the other backend, or holds the state of other callbacks.
        """
        run = self.run_parts
        if not saved.get("distributed"):
            raise ValueError("the checkpoint is of a single-process run, not a distributed one")
        actors, shards = len(saved["progress"]["blocks"]), len(saved["shards"])
        if actors != len(run.progress.blocks) or shards != len(run.shards):
            raise ValueError(
                f"the checkpoint has {actors} actors and {shards} shards, this run "
                f"{len(run.progress.blocks)} and {len(run.shards)}"
            )
        if (saved["actors"] is None) != (not isinstance(run, SyncRun)):
            raise ValueError("the checkpoint is of another distributed backend than this run")
        if len(saved["callbacks"]) != len(self.callbacks):
            raise ValueError("the checkpoint holds the state of other callbacks than this run's")
        run.learner.load_state_dict(saved["learner"])
        run.load_parts_state(saved)
        run.progress = type(run.progress)(**saved["progress"])
        run.publish()
        self.state = TrainState(**saved["state"])
        if (self.state.stop_reason or "").startswith("divergence"):
            self.state.stop, self.state.stop_reason = False, None
        for callback, state in zip(self.callbacks, saved["callbacks"], strict=True):
            callback.load_state_dict(state)
        if self.logger is not None and saved["logger"] is not None:
            self.logger.load_state_dict(saved["logger"])


def build_distributed_trainer(
    config: Config,
    callbacks: Sequence[Callback] = (),
    given: dict[str, Any] | None = None,
    run_dir: Path | None = None,
    *,
    resuming: bool = False,
) -> DistributedTrainer:
    """The trainer of ``config.distributed`` (``config`` is copied and records what ran),
    with the config's callbacks and ``callbacks``. Parts come by name only (each actor and
    shard builds its own from the config): ``given`` parts that are not None are refused, as
    are a learner other than ``replay`` and ``train.num_envs`` > 1.

    Args:
        config: The run's config (copied, not changed); its ``distributed`` section lays the
            run out.
        callbacks: Extra callbacks, after the configured ones.
        given: Parts by name as ``build_trainer`` takes them (``network``, ``replay``, ...);
            each must be None. None: none given.
        run_dir: The run's directory (logs, config.json, checkpoints); on the Ray backend a
            local Ray's temporary files go under ``run_dir/ray`` when its socket paths fit;
            None: no files, and a short temp directory for Ray.
        resuming: Whether ``run_dir`` may hold the run already (to resume it).

    Returns:
        The trainer, with the run directory's logger and checkpoints.

    Raises:
        ConfigError: If a part is given as an object, the learner is not ``replay``,
            ``train.num_envs`` is not 1, or a distributed setting is invalid.
        ValueError: If ``distributed.actors`` < 1.
        RuntimeError: On the Ray backend: if Ray is not installed, or the actors and shards
            do not start in time.
        RunDirError: If ``run_dir`` is a file, or holds config.json and not ``resuming``.
    """
    objects = sorted(name for name, part in (given or {}).items() if part is not None)
    if objects:
        raise ConfigError(
            f"a distributed run builds its parts from the config in every actor and shard: "
            f"give {', '.join(objects)} by registered name, not as objects"
        )
    if config.learner.name != "replay" or config.train.num_envs != 1:
        raise ConfigError(
            "a distributed run learns from replay (learner 'replay') with train.num_envs 1: "
            "set the envs of each actor with distributed.envs_per_actor"
        )
    config = copy.deepcopy(config)
    config.train.vector = "sync"  # each actor's envs
    extra = list(callbacks)
    if extra:
        config.objects["callbacks"] = ", ".join(registry.origin(c) for c in extra)
    configured = [*default_callbacks(config), *extra]
    if run_dir is not None:  # before any Ray process writes there
        check_run_dir(run_dir, resuming=resuming)
    if config.distributed.backend == "ray":
        from dqnlib.distributed.ray_run import build_ray_run

        run: SyncRun | RayRun = build_ray_run(config, run_dir)
    else:
        run = build_sync_run(config)
    try:
        logger, checkpoints = (
            (None, []) if run_dir is None else open_run_dir(config, run_dir, resuming=resuming)
        )
    except BaseException:
        run.close()
        raise
    return DistributedTrainer(
        run,
        config.train,
        callbacks=[*configured, *checkpoints],
        logger=logger,
        throughput_every_s=config.distributed.throughput_every_s,
        config=config,
    )
