"""The trainer of a distributed run: the same callbacks (evaluation, early stopping with the
freeze rule, the divergence guard, checkpoints), CSV logs and ``--resume`` as a
single-process run, over actors, shards and a learner."""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

from dqnlib import registry
from dqnlib.callbacks import Callback, TrainerCallback
from dqnlib.config import Config, ConfigError
from dqnlib.distributed.sync import SyncRun, build_sync_run
from dqnlib.loop import STATE_VERSION, TrainConfig, TrainerRecords, TrainState
from dqnlib.run_log import RunLogger


class ActorsView:
    """What callbacks read of a trainer's collector, over every actor."""

    def __init__(self, run: SyncRun) -> None:
        self.run = run

    @property
    def num_envs(self) -> int:
        """Envs over all actors."""
        return sum(actor.env.num_envs for actor in self.run.actors)

    @property
    def at_episode_boundary(self) -> bool:
        """Every actor's envs just ended their episodes (where a resume is exact)."""
        return all(actor.at_episode_boundary for actor in self.run.actors)

    @property
    def env(self) -> gym.vector.VectorEnv:
        """The first actor's vector env."""
        return self.run.actors[0].env


class DistributedTrainer(TrainerRecords):
    """Runs ``run`` (actors, shards, learner) for ``settings.total_steps`` env steps.

    Each round of the run is one "step" for the callbacks (``on_step``), its finished
    episodes are numbered in the order they arrive (episodes.csv gains ``actor`` and
    ``weights_version``), every ``log_every_updates``-th update is logged, and a callback
    that freezes learning stops the learner while the actors keep playing.
    """

    def __init__(
        self,
        run: SyncRun,
        settings: TrainConfig,
        *,
        callbacks: Sequence[TrainerCallback] = (),
        logger: RunLogger | None = None,
    ) -> None:
        self.run_parts = run
        self.agent = run.learner.agent
        self.collector = ActorsView(run)
        self.settings = settings
        self.callbacks = list(callbacks)
        self.logger = logger
        self.state = TrainState(next_update_step=max(settings.learning_starts, 1))
        self.last_stats = None
        self.last_max_abs_reward = 0.0
        self.config: Config | None = None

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
        while state.step < self.settings.total_steps and not state.stop:
            run.learning = state.learning
            episodes, stats = run.step(self.settings.log_every_updates)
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
        for callback in self.callbacks:
            callback.on_training_end(self)
        if self.logger is not None:
            self.logger.flush()
        return state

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
            "shards": [shard.state_dict() for shard in run.shards],
            "actors": [actor.state_dict() for actor in run.actors],
            "progress": run.progress.state_dict(),
            "state": dataclasses.asdict(self.state),
            "callbacks": [callback.state_dict() for callback in self.callbacks],
            "logger": None if self.logger is None else self.logger.state_dict(),
        }

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()``: the next ``run()`` continues the run (an actor caught
        mid-episode starts that env anew, the episode cut as a truncation)."""
        run = self.run_parts
        if not saved.get("distributed"):
            raise ValueError("the checkpoint is of a single-process run, not a distributed one")
        if len(saved["actors"]) != len(run.actors) or len(saved["shards"]) != len(run.shards):
            raise ValueError(
                f"the checkpoint has {len(saved['actors'])} actors and {len(saved['shards'])} "
                f"shards, this run {len(run.actors)} and {len(run.shards)}"
            )
        if len(saved["callbacks"]) != len(self.callbacks):
            raise ValueError("the checkpoint holds the state of other callbacks than this run's")
        run.learner.load_state_dict(saved["learner"])
        for shard, state in zip(run.shards, saved["shards"], strict=True):
            shard.load_state_dict(state)
        for actor, state in zip(run.actors, saved["actors"], strict=True):
            actor.load_state_dict(state)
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
    config: Config, callbacks: Sequence[Callback] = (), given: dict[str, Any] | None = None
) -> DistributedTrainer:
    """The trainer of ``config.distributed`` (``config`` is copied and records what ran),
    with the config's callbacks and ``callbacks``. Parts come by name only (each actor and
    shard builds its own from the config): ``given`` parts that are not None are refused, as
    are a learner other than ``replay`` and ``train.num_envs`` > 1."""
    from dqnlib.build import default_callbacks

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
    trainer = DistributedTrainer(
        build_sync_run(config), config.train, callbacks=[*default_callbacks(config), *extra]
    )
    trainer.config = config
    return trainer
