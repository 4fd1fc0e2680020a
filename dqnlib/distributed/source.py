"""A distributed run as the trainer's source: actors, shards and a learner stepped a round at
a time, so the one ``Trainer`` gives it the callbacks (evaluation, early stopping with the
freeze rule, the divergence guard, checkpoints), CSV logs and ``--resume`` of a
single-process run."""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from dqnlib import registry
from dqnlib._moved import moved_name
from dqnlib.builders.running import default_callbacks
from dqnlib.config import Config, ConfigError
from dqnlib.distributed.ray_processes import ActorsDeadError
from dqnlib.distributed.sync import SyncRun, build_sync_run
from dqnlib.distributed.throughput import ThroughputLog
from dqnlib.episodes import StepOutcome
from dqnlib.run.files import check_run_dir, open_run_dir
from dqnlib.run.outputs import finish_run, save_best
from dqnlib.training.hooks import Callback
from dqnlib.training.trainer import Trainer

if TYPE_CHECKING:
    from dqnlib.distributed.ray_run import RayRun


class DistributedSource:
    """``run`` (a ``SyncRun`` or a ``RayRun``) as a ``Source`` that learns itself.

    Each round of the run is one step for the trainer: its finished episodes in the order
    they arrive (episodes.csv gains ``actor`` and ``weights_version``), the stats of every
    ``log_every``-th update, the run's events (an actor or shard lost) and, every
    ``throughput_every_s`` seconds, rows of throughput.csv. While ``learning`` is False the
    learner pauses and the actors keep playing.

    Args:
        run: The run's parts.
        log_every: Return the stats of every ``log_every``-th update (``train.log_every_updates``).
        throughput_every_s: Seconds between two rows of throughput.csv; 0: none.
    """

    learns = True
    dropped = 0  # the actors' collectors keep their own counts

    def __init__(self, run: SyncRun | RayRun, log_every: int, throughput_every_s: float = 0.0):
        self.run = run
        self.log_every = log_every
        self.throughput = ThroughputLog(throughput_every_s)

    @property
    def learning(self) -> bool:
        """Whether the learner updates (False: a frozen policy keeps acting)."""
        return self.run.learning

    @learning.setter
    def learning(self, value: bool) -> None:
        self.run.learning = value

    @property
    def num_envs(self) -> int:
        """Envs over all actors."""
        return self.run.num_envs

    @property
    def step_count(self) -> int:
        """Env steps of all actors."""
        return self.run.progress.env_steps

    @property
    def env(self) -> gym.vector.VectorEnv:
        """The first actor's vector env (its spaces are every actor's)."""
        return self.run.env

    @property
    def at_episode_boundary(self) -> bool:
        """Every actor's envs just ended their episodes."""
        return self.run.at_episode_boundary

    @property
    def start_seconds(self) -> float | None:
        """On Ray: seconds from starting Ray to the first round (its processes up, a resume's
        replay loaded); None before it, and on the sync backend (nothing to start)."""
        return None if isinstance(self.run, SyncRun) else self.run.start_seconds

    def start(self) -> None:
        """Start the throughput clock (the actors' envs started when they were built)."""
        self.throughput.start(self.run)

    def step(self) -> StepOutcome:
        """One round of the run.

        Returns:
            The round's episodes, logged updates, events and throughput rows.
        """
        run = self.run
        try:
            episodes, stats = run.step(self.log_every)
        except ActorsDeadError as err:  # the run ends as a stop: checkpoint, model.pt
            why = f"{err}; fix the cause, then dqnlib train --resume RUN_DIR continues"
            return StepOutcome(0, [], 0.0, None, (), run.take_events(), (), stop_reason=why)
        events = run.take_events()
        rows = [("throughput", row) for row in self.throughput.rows(run)]
        return StepOutcome(0, episodes, run.max_abs_reward, None, stats, events, rows)

    def final_rows(self) -> list[tuple[str, dict[str, Any]]]:
        """The last throughput.csv rows."""
        return [("throughput", row) for row in self.throughput.rows(self.run, final=True)]

    def reset_finished(self) -> None:
        """Nothing: each actor resets its own envs."""

    def close(self) -> None:
        """Stop the run's actors and shards (on Ray: their processes, and a local Ray)."""
        self.run.close()

    def state_dict(self) -> dict[str, Any]:
        """The learner (networks, optimizer, its sampling generator), every shard's replay,
        every actor's collector and exploration, and the run's counters."""
        run = self.run
        return {
            "learner": run.learner.state_dict(),
            **run.parts_state(),
            "progress": run.progress.state_dict(),
        }

    def load_state_dict(self, saved: Mapping[str, Any]) -> None:
        """Restore ``state_dict()`` (an actor caught mid-episode starts that env anew, the
        episode cut as a truncation).

        Args:
            saved: What ``state_dict()`` returned.

        Raises:
            ValueError: If ``saved`` is of other numbers of actors or shards, or of the other
                backend.
        """
        run = self.run
        actors, shards = len(saved["progress"]["blocks"]), len(saved["shards"])
        if actors != len(run.progress.blocks) or shards != len(run.shards):
            raise ValueError(
                f"the checkpoint has {actors} actors and {shards} shards, this run "
                f"{len(run.progress.blocks)} and {len(run.shards)}"
            )
        if (saved["actors"] is None) != (not isinstance(run, SyncRun)):
            raise ValueError("the checkpoint is of another distributed backend than this run")
        run.learner.load_state_dict(saved["learner"])
        run.load_parts_state(saved)
        run.progress = type(run.progress)(**saved["progress"])
        run.publish()


def build_distributed_trainer(
    config: Config,
    callbacks: Sequence[Callback] = (),
    given: dict[str, Any] | None = None,
    run_dir: Path | None = None,
    *,
    progress: bool | None = None,
    resuming: bool = False,
) -> Trainer:
    """The trainer over ``config.distributed``'s run (``config`` is copied and records what
    ran), with the config's callbacks and ``callbacks``. Parts come by name only (each actor
    and shard builds its own from the config): ``given`` parts that are not None are refused,
    as are a learner other than ``replay`` and ``train.num_envs`` > 1.

    Args:
        config: The run's config (copied, not changed); its ``distributed`` section lays the
            run out.
        callbacks: Extra callbacks, after the configured ones.
        given: Parts by name as ``build_trainer`` takes them (``network``, ``replay``, ...);
            each must be None. None: none given.
        run_dir: The run's directory (logs, config.json, checkpoints); on the Ray backend a
            local Ray's temporary files go under ``run_dir/ray`` when its socket paths fit;
            None: no files, and a short temp directory for Ray.
        progress: Whether to show a progress bar; None: when stderr is a terminal.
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
    on_best = None if run_dir is None else functools.partial(save_best, run_dir=run_dir)
    configured = [*default_callbacks(config, on_best), *extra]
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
    source = DistributedSource(
        run, config.train.log_every_updates, config.distributed.throughput_every_s
    )
    return Trainer(
        run.learner.agent,
        source,
        config.train,
        callbacks=[*configured, *checkpoints],
        logger=logger,
        progress=progress,
        config=config,
        finish=None if run_dir is None else functools.partial(finish_run, run_dir=run_dir),
    )


def __getattr__(name: str) -> Any:
    """``DistributedTrainer``, the second trainer class of 0.2 (now the one ``Trainer``)."""
    return moved_name(__name__, name)
