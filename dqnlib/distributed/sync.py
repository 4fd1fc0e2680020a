"""The synchronous backend: actors, shards and the learner of a distributed run in one
process, stepped in a fixed order, so that their logic is tested fast and deterministically
(the Ray backend runs the same classes in their own processes)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from dqnlib.agents import UpdateStats
from dqnlib.config import Config
from dqnlib.config.running import DistributedConfig
from dqnlib.distributed.actor import ApeXActor
from dqnlib.distributed.layout import Layout
from dqnlib.distributed.learner import ShardedLearner
from dqnlib.distributed.packing import choose_codec
from dqnlib.distributed.rate import RateControl
from dqnlib.distributed.shard import ReplayShard
from dqnlib.episodes import EpisodeRecord


@dataclass
class Progress:
    """Counters of a distributed run (what the throughput CSV reports).

    Args:
        env_steps: Env steps taken, over all actors.
        updates: Learner updates done.
        blocks: Blocks sent, per actor.
        actor_steps: Env steps, per actor.
        weight_lag_max: The most learner updates any block's weights were behind when it arrived.
        weight_lag_sum: Those lags summed over all blocks.
        episodes: Episodes ended, over all actors.
    """

    env_steps: int = 0
    updates: int = 0
    blocks: list[int] = field(default_factory=list)
    """Blocks sent, per actor."""
    actor_steps: list[int] = field(default_factory=list)
    """Env steps, per actor."""
    weight_lag_max: int = 0
    """The most learner updates any block's weights were behind when it arrived."""
    weight_lag_sum: int = 0
    """Their sum over all blocks (mean lag: this / ``sum(blocks)``)."""
    episodes: int = 0

    def state_dict(self) -> dict[str, Any]:
        """The counters as plain values."""
        return dataclasses.asdict(self)


class SyncRun:
    """One process: each round, every actor that the rate control lets send collects a
    block, its shard stores it, and the learner then updates while it is behind the replay
    ratio, publishing its weights every ``weight_sync_period`` updates.

    Args:
        actors: The actors, actor i at index i (``ApeXActor.actor``).
        shards: The replay shards; actor i sends to shard ``i % len(shards)``.
        learner: The learner over ``shards``.
        rate: The rate control of the actors and the learner.
        weight_sync_period: Learner updates between two weight publications (the actors also
            get the learner's weights at the start).
    """

    def __init__(
        self,
        actors: list[ApeXActor],
        shards: list[ReplayShard],
        learner: ShardedLearner,
        rate: RateControl,
        weight_sync_period: int,
    ) -> None:
        self.actors, self.shards, self.learner, self.rate = actors, shards, learner, rate
        self.weight_sync_period = weight_sync_period
        self.learning = True
        """False: the learner does not update (a frozen policy keeps acting)."""
        self.max_abs_reward = 0.0
        """The largest |reward| of the latest round."""
        self.progress = Progress(blocks=[0] * len(actors), actor_steps=[0] * len(actors))
        self.publish()

    @property
    def num_envs(self) -> int:
        """Envs over all actors."""
        return sum(actor.env.num_envs for actor in self.actors)

    @property
    def at_episode_boundary(self) -> bool:
        """Every actor's envs just ended their episodes (where a resume is exact)."""
        return all(actor.at_episode_boundary for actor in self.actors)

    @property
    def env(self) -> gym.vector.VectorEnv:
        """The first actor's vector env (its spaces are every actor's)."""
        return self.actors[0].env

    def shard_sizes(self) -> list[int]:
        """Transitions held by each shard."""
        return [len(shard) for shard in self.shards]

    def in_flight(self) -> list[int]:
        """Blocks on their way from each actor (none here: a block is stored as it is made)."""
        return [0] * len(self.actors)

    def take_events(self) -> list[tuple[str, dict[str, Any]]]:
        """Events since the last call (an actor or shard lost; none in one process)."""
        return []

    def parts_state(self) -> dict[str, Any]:
        """Every shard's replay and every actor's collector and exploration."""
        return {
            "shards": [shard.state_dict() for shard in self.shards],
            "actors": [actor.state_dict() for actor in self.actors],
        }

    def load_parts_state(self, state: dict[str, Any]) -> None:
        """Restore ``parts_state()``.

        Args:
            state: What ``parts_state()`` returned (a trainer's saved state holds it too).
        """
        for shard, saved in zip(self.shards, state["shards"], strict=True):
            shard.load_state_dict(saved)
        for actor, saved in zip(self.actors, state["actors"], strict=True):
            actor.load_state_dict(saved)

    def shard_of(self, actor: int) -> ReplayShard:
        """Actor i sends to shard ``i % shards``.

        Args:
            actor: The actor's 0-based index.

        Returns:
            The shard it sends to.
        """
        return self.shards[actor % len(self.shards)]

    def publish(self) -> None:
        """Send the learner's weights to every actor."""
        weights, version = self.learner.weights(), self.learner.agent.num_updates
        for actor in self.actors:
            actor.set_weights(weights, version)

    def step(self, log_every: int = 0) -> tuple[list[EpisodeRecord], list[UpdateStats]]:
        """One round of collecting and learning (no updates while ``learning`` is False):
        the episodes that ended, and the stats of every ``log_every``-th update (0: none).

        Args:
            log_every: Return the stats of every ``log_every``-th update (counted over the
                run); 0: none.

        Returns:
            The episodes that ended in the round, and the stats of its logged updates.

        Raises:
            RuntimeError: If the rate control lets neither the actors nor the learner move.
        """
        p = self.progress
        before = (p.env_steps, p.updates)
        episodes: list[EpisodeRecord] = []
        stats: list[UpdateStats] = []
        self.max_abs_reward = 0.0
        for actor in self.actors:
            if self.learning and not self.rate.actors_may_send(p.env_steps, p.updates):
                break  # a frozen learner holds nobody back: the actors keep playing
            block = actor.collect()
            self.shard_of(actor.actor).add(block)
            p.env_steps += block.env_steps
            p.actor_steps[actor.actor] += block.env_steps
            p.blocks[actor.actor] += 1
            lag = p.updates - block.weights_version
            p.weight_lag_max, p.weight_lag_sum = max(p.weight_lag_max, lag), p.weight_lag_sum + lag
            p.episodes += len(block.episodes)
            episodes += block.episodes
            self.max_abs_reward = max(self.max_abs_reward, block.max_abs_reward)
        while (
            self.learning
            and len(self.learner)
            and self.rate.learner_may_update(p.env_steps, p.updates)
        ):
            logged = log_every > 0 and (p.updates + 1) % log_every == 0
            result = self.learner.update(p.env_steps, with_stats=logged)
            if result is not None:
                stats.append(result)
            p.updates += 1
            if p.updates % self.weight_sync_period == 0:
                self.publish()
        if (p.env_steps, p.updates) == before:  # neither side may move: a rate-control bug
            raise RuntimeError(
                f"the distributed run is stalled at {p.env_steps} env steps and {p.updates} "
                f"updates: the rate control lets neither the actors nor the learner go on"
            )
        return episodes, stats

    def run(self, total_steps: int) -> Progress:
        """Rounds until the actors have taken ``total_steps`` env steps.

        Args:
            total_steps: Env steps over all actors (the last round may take a few more).

        Returns:
            The run's counters.

        Raises:
            RuntimeError: If the run stalls (see ``step``).
        """
        while self.progress.env_steps < total_steps:
            self.step()
        return self.progress

    def close(self) -> None:
        """Close every actor's envs."""
        for actor in self.actors:
            actor.close()


def build_sync_run(config: Config, settings: DistributedConfig | None = None) -> SyncRun:
    """Actors, shards and the learner of ``config`` as ``settings`` (default: the config's
    ``distributed`` section) lays them out, all in this process.

    Args:
        config: The run's config (copied, not changed).
        settings: The distributed settings; None: ``config.distributed``.

    Returns:
        The run, the actors given the learner's initial weights.

    Raises:
        ConfigError: If a distributed setting is invalid.
        ValueError: If ``settings.actors`` < 1.
    """
    layout = Layout.of(config, settings)
    shards = [ReplayShard(layout.replay(i)) for i in range(layout.settings.shards)]
    learner = layout.learner(shards)
    # Nothing travels in one process: compress only when asked to (lz4 must then be there).
    codec = choose_codec("lz4") if layout.settings.compress == "lz4" else "none"
    actors = [
        ApeXActor(layout.config, **layout.actor_kwargs(i, codec))
        for i in range(layout.settings.actors)
    ]
    return SyncRun(actors, shards, learner, layout.rate(), layout.settings.weight_sync_period)
