"""The Ray backend: actors and replay shards in processes of their own, all running at once,
and the learner in this process, under the same rate control as the synchronous backend.

Each round this process stores the blocks that arrived (the transitions go from the actor's
process to the shard's through Ray's object store, not through here), starts the next
block of every actor the rate control lets run, and updates while the learner is behind the
replay ratio, asking the shards for the next batch before learning from the current one.
An actor that dies is restarted (its running episode is lost); a shard that dies restarts
empty; each is an event in events.csv."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

from dqnlib._moved import moved_name
from dqnlib.agents import UpdateStats
from dqnlib.config import Config, ConfigError
from dqnlib.distributed.layout import Layout
from dqnlib.distributed.learner import ShardedLearner
from dqnlib.distributed.packing import choose_codec
from dqnlib.distributed.rate import RateControl
from dqnlib.distributed.ray_parts import RemoteShard, ShardLostError
from dqnlib.distributed.ray_processes import RayProcesses, task_error_line
from dqnlib.distributed.ray_session import RaySession
from dqnlib.distributed.sync import Progress
from dqnlib.envs.make import make_vec_env
from dqnlib.episodes import EpisodeRecord

#: Updates between two looks at the actors' blocks while the learner is behind.
UPDATES_PER_LOOK = 8
#: Blocks asked of each actor ahead: it starts the next as soon as it sends one.
BLOCKS_IN_FLIGHT = 2


class RayRun:
    """A distributed run on Ray (see the module's docstring); ``close`` stops every process
    it started.

    Args:
        layout: The run's layout: its config, settings and spaces.
        session: The Ray the processes start in (``close`` closes it).
        prefetch: Whether the learner asks for the next batch before learning from its own.

    Raises:
        StartError: If an actor or shard could not start (``ray_processes``).
        ValueError: If ``distributed.compress`` is "lz4" and lz4 is not installed.
    """

    def __init__(self, layout: Layout, session: RaySession, prefetch: bool = True) -> None:
        self.layout, self.session = layout, session
        settings = layout.settings
        self.weight_sync_period = settings.weight_sync_period
        self.rate: RateControl = layout.rate()
        self.processes = RayProcesses(layout, choose_codec(settings.compress))
        self.shards = [
            RemoteShard(h, i, u)
            for i, (h, u) in enumerate(
                zip(self.processes.shard_handles, self.processes.uses_priorities, strict=True)
            )
        ]
        self.learner: ShardedLearner = layout.learner(self.shards, prefetch=prefetch)
        self.learning = True
        self.max_abs_reward = 0.0
        self.progress = Progress(blocks=[0] * settings.actors, actor_steps=[0] * settings.actors)
        # header ref -> (actor, block ref, the actor's incarnation when the block was asked for)
        self._collecting: dict[Any, tuple[int, Any, int]] = {}
        self._adding: dict[Any, int] = {}  # shard add ref -> shard
        self._weights_ref: Any = None
        self.start_seconds: float | None = None
        """Seconds from the session's start of Ray to the first round (Ray, the actors and
        shards, and a resume's loading of them); None before the first round."""
        self._probe = make_vec_env(
            layout.config.env_id,
            1,
            vector="sync",
            imports=layout.config.imports,
            **layout.config.env_kwargs,
        )
        self.publish()

    # What the trainer reads -------------------------------------------------------------
    @property
    def num_envs(self) -> int:
        """Envs over all actors."""
        return self.layout.streams

    @property
    def at_episode_boundary(self) -> bool:
        """Always True: the actors run on while a checkpoint is taken, so no moment is more
        exact than another (a resume starts every actor's envs anew)."""
        return True

    @property
    def env(self) -> gym.vector.VectorEnv:
        """A vector env of one env in this process, for its spaces."""
        return self._probe

    def shard_sizes(self) -> list[int]:
        """Transitions held by each shard, as last reported."""
        return [len(shard) for shard in self.shards]

    def in_flight(self) -> list[int]:
        """Blocks being collected per actor (0 or 1)."""
        counts = [0] * len(self.processes.actor_handles)
        for actor, _, _ in self._collecting.values():
            counts[actor] += 1
        return counts

    def take_events(self) -> list[tuple[str, dict[str, Any]]]:
        """Events since the last call (actors started, lost, restarted; shards lost)."""
        events, self.processes.events = self.processes.events, []
        return events

    # Weights ----------------------------------------------------------------------------
    def publish(self) -> None:
        """Put the learner's weights in the object store once and send every live actor a
        reference (applied after the block it is collecting)."""
        import ray

        self._weights_ref = ray.put(self.learner.weights())
        version = self.learner.agent.num_updates
        for i, handle in enumerate(self.processes.actor_handles):
            if self.processes.alive[i]:
                handle.set_weights.remote(self._weights_ref, version)

    # One round ----------------------------------------------------------------------------
    def _start_blocks(self) -> None:
        p = self.progress
        in_flight = self.in_flight()
        for _ in range(BLOCKS_IN_FLIGHT):
            for i, handle in enumerate(self.processes.actor_handles):
                if not self.processes.alive[i] or in_flight[i] >= BLOCKS_IN_FLIGHT:
                    continue
                if self.learning and not self.rate.actors_may_send(p.env_steps, p.updates):
                    return
                header, block = handle.collect.options(num_returns=2).remote()
                self._collecting[header] = (i, block, self.processes.incarnations[i])
                in_flight[i] += 1

    def _learner_may_update(self) -> bool:
        p = self.progress
        return (
            self.learning
            and len(self.learner) > 0
            and self.rate.learner_may_update(p.env_steps, p.updates)
        )

    def _actor_lost(self, actor: int) -> None:
        """A block of ``actor`` failed: restart it with the current weights, or give it up."""
        self.processes.actor_lost(actor, self._weights_ref, self.learner.agent.num_updates)

    def _receive(self, ready: list[Any]) -> list[EpisodeRecord]:
        import ray

        p, episodes = self.progress, []
        for ref in ready:
            if ref in self._adding:
                shard = self._adding.pop(ref)
                try:
                    size, _ = ray.get(ref)
                except ray.exceptions.RayActorError:
                    self._shard_lost(shard)
                    continue
                self.shards[shard].size = size
                continue
            actor, block, incarnation = self._collecting.pop(ref)
            try:
                header = ray.get(ref)
            except ray.exceptions.RayActorError:
                self._actor_lost(actor)
                continue
            except ray.exceptions.RayTaskError as err:  # its env or policy raised
                if incarnation == self.processes.incarnations[actor]:  # not an earlier life's
                    weights, version = self._weights_ref, self.learner.agent.num_updates
                    self.processes.actor_raised(actor, task_error_line(err), weights, version)
                continue
            shard = self._shard_for(actor)
            self._adding[self.processes.shard_handles[shard].add.remote(block)] = shard
            p.env_steps += header.env_steps
            p.actor_steps[actor] += header.env_steps
            p.blocks[actor] += 1
            lag = p.updates - header.weights_version
            p.weight_lag_max, p.weight_lag_sum = max(p.weight_lag_max, lag), p.weight_lag_sum + lag
            p.episodes += len(header.episodes)
            episodes += header.episodes
            self.max_abs_reward = max(self.max_abs_reward, header.max_abs_reward)
        return episodes

    def _shard_for(self, actor: int) -> int:
        """Actor i sends to shard ``i % shards``, or to a live one if that one is given up."""
        live = [j for j, ok in enumerate(self.processes.shard_alive) if ok]
        home = actor % len(self.shards)
        return home if self.processes.shard_alive[home] else live[actor % len(live)]

    def _shard_lost(self, shard: int) -> None:
        """A call to ``shard`` failed: on a new loss its count is zeroed and the learner's
        prefetched batch (possibly from it) dropped."""
        if self.processes.shard_lost(shard, self.shards[shard].size):
            self.shards[shard].lost()
            self.learner.discard_prefetched()

    def step(self, log_every: int = 0) -> tuple[list[EpisodeRecord], list[UpdateStats]]:
        """One round: blocks started (up to ``BLOCKS_IN_FLIGHT`` per actor), those that
        arrived stored and their actors' next ones started, then updates while behind.

        Args:
            log_every: Return the stats of every ``log_every``-th update (counted over the
                run); 0: none.

        Returns:
            The episodes of the blocks received, and the stats of the round's logged updates
                (a round makes at most ``UPDATES_PER_LOOK`` updates).

        Raises:
            RuntimeError: If no block is on its way and the learner may not update, or every
                actor has died.
        """
        import ray

        if self.start_seconds is None:
            self.start_seconds = round(time.perf_counter() - self.session.began, 2)
        p = self.progress
        before = (p.env_steps, p.updates)
        stats: list[UpdateStats] = []
        self.max_abs_reward = 0.0
        self._start_blocks()
        waiting = [*self._collecting, *self._adding]
        timeout = 0.0 if self._learner_may_update() else 1.0
        ready = []
        if waiting:
            ready, _ = ray.wait(waiting, num_returns=1, timeout=timeout)
            if ready:
                ready, _ = ray.wait(waiting, num_returns=len(waiting), timeout=0)
        episodes = self._receive(ready)
        self._start_blocks()  # the actors that just sent go on at once
        done = 0
        while done < UPDATES_PER_LOOK and self._learner_may_update():
            logged = log_every > 0 and (p.updates + 1) % log_every == 0
            try:
                result = self.learner.update(p.env_steps, with_stats=logged)
            except ShardLostError as lost:
                self._shard_lost(lost.shard)
                break
            if result is not None:
                stats.append(result)
            p.updates += 1
            done += 1
            if p.updates % self.weight_sync_period == 0:
                self.publish()
        if not self.learning:
            self.learner.discard_prefetched()
        idle = not self._collecting and not self._adding
        if (p.env_steps, p.updates) == before and idle and not self._learner_may_update():
            raise RuntimeError(
                f"the distributed run is stalled at {p.env_steps} env steps and {p.updates} "
                f"updates: no block is on its way and the learner may not update"
            )
        return episodes, stats

    # State --------------------------------------------------------------------------------
    def parts_state(self) -> dict[str, Any]:
        """Every shard's replay (fetched from its process) and the actors' incarnations (the
        actors' envs are not saved: they run on while the checkpoint is taken)."""
        import ray

        states = ray.get([h.state_dict.remote() for h in self.processes.shard_handles])
        return {"shards": states, "actors": None, "incarnations": list(self.processes.incarnations)}

    def load_parts_state(self, state: dict[str, Any]) -> None:
        """Fill the shards from ``parts_state()`` and start every actor anew, on env seeds
        past those of its earlier lives.

        Args:
            state: What ``parts_state()`` returned (a trainer's saved state holds it too).
        """
        import ray

        for shard, (size, generation) in zip(
            self.shards,
            ray.get(
                [
                    h.load_state_dict.remote(s)
                    for h, s in zip(self.processes.shard_handles, state["shards"], strict=True)
                ]
            ),
            strict=True,
        ):
            shard.size, shard.generation = size, generation
        saved = state.get("incarnations") or [0] * len(self.processes.actor_handles)
        self.processes.incarnations = [n + 1 for n in saved]
        ray.get(
            [
                h.restart.remote(n)
                for h, n in zip(
                    self.processes.actor_handles, self.processes.incarnations, strict=True
                )
            ]
        )

    def close(self) -> None:
        """Stop the actors and shards, and the local Ray if the run started it."""
        self.processes.kill()
        self._probe.close()
        self.session.close()


ACTORS_PER_CORE = 4
"""A local Ray starts one process per actor: at most this many per core of this machine."""


def check_local_actors(actors: int, address: str | None) -> None:
    """Refuse more actors than a local Ray should start here (a cluster address lifts it).

    Args:
        actors: ``distributed.actors``.
        address: ``distributed.address`` (None: a local Ray).

    Raises:
        ConfigError: If a local Ray would get more than ``ACTORS_PER_CORE`` per core.
    """
    cores = os.cpu_count() or 1
    limit = ACTORS_PER_CORE * cores
    if address is None and actors > limit:
        raise ConfigError(
            f"distributed.actors must be at most {limit} ({ACTORS_PER_CORE} per core of this "
            f"machine's {cores}) for a local Ray, got {actors}: each actor is a process; "
            "give distributed.address to run more on a cluster"
        )


def build_ray_run(config: Config, run_dir: Path | None = None) -> RayRun:
    """A Ray run of ``config`` (its ``distributed`` section): a local Ray with temporary
    files under ``run_dir/ray`` (or a short temp path), or the cluster at its ``address``.

    Args:
        config: The run's config (copied, not changed).
        run_dir: The run's directory, for a local Ray's temporary files; None: a short temp
            directory.

    Returns:
        The run (its ``actor_started`` and ``ray_started`` events waiting in ``take_events``).

    Raises:
        RuntimeError: If Ray is not installed.
        StartError: If an actor or shard could not start, or not in time.
        Interrupted: If SIGTERM came while Ray started (``RaySession``).
        ConfigError: If a distributed setting is invalid, or a local Ray would get more than
            ``ACTORS_PER_CORE`` actors per core of this machine.
        ValueError: If ``distributed.actors`` < 1.
    """
    from dqnlib.distributed.ray_session import ray_available

    check_local_actors(config.distributed.actors, config.distributed.address)
    if not ray_available():
        raise RuntimeError("distributed.backend 'ray' needs Ray: pip install 'dqnlib[distributed]'")
    layout = Layout.of(config)
    cpus = max(os.cpu_count() or 1, layout.settings.actors)
    session = RaySession(layout.settings.address, run_dir, cpus)
    started = time.perf_counter()
    try:
        run = RayRun(layout, session)
    except BaseException:
        session.close()
        raise
    run.processes.events.append(
        (
            "ray_started",
            {
                "seconds": round(time.perf_counter() - started, 2),
                "temp_dir": str(session.temp_dir or ""),
            },
        )
    )
    return run


def __getattr__(name: str) -> Any:
    """``StartError`` and ``START_TIMEOUT_S``, from ``ray_processes`` where they live now."""
    return moved_name(__name__, name)
