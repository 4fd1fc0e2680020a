"""The synchronous backend: actors, shards and the learner of a distributed run in one
process, stepped in a fixed order, so that their logic is tested fast and deterministically
(the Ray backend runs the same classes in their own processes)."""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any

from dqnlib.agent import UpdateStats
from dqnlib.build import apply_cpu_settings, build_agent, build_replay
from dqnlib.collector import EpisodeRecord
from dqnlib.config import Config
from dqnlib.distributed.actor import ApeXActor
from dqnlib.distributed.learner import ShardedLearner
from dqnlib.distributed.rate import RateControl
from dqnlib.distributed.settings import DistributedConfig
from dqnlib.distributed.shard import ReplayShard
from dqnlib.envs.make import make_env


@dataclass
class Progress:
    """Counters of a distributed run (what the throughput CSV reports)."""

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


def replay_ratio(config: Config, settings: DistributedConfig) -> float:
    """Updates per env step: the setting, else the single-process trainer's."""
    if settings.replay_ratio is not None:
        return settings.replay_ratio
    return config.train.gradient_steps / config.train.train_every


class SyncRun:
    """One process: each round, every actor that the rate control lets send collects a
    block, its shard stores it, and the learner then updates while it is behind the replay
    ratio, publishing its weights every ``weight_sync_period`` updates."""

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

    def shard_of(self, actor: int) -> ReplayShard:
        """Actor i sends to shard ``i % shards``."""
        return self.shards[actor % len(self.shards)]

    def publish(self) -> None:
        """Send the learner's weights to every actor."""
        weights, version = self.learner.weights(), self.learner.agent.num_updates
        for actor in self.actors:
            actor.set_weights(weights, version)

    def step(self, log_every: int = 0) -> tuple[list[EpisodeRecord], list[UpdateStats]]:
        """One round of collecting and learning (no updates while ``learning`` is False):
        the episodes that ended, and the stats of every ``log_every``-th update (0: none)."""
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
        """Rounds until the actors have taken ``total_steps`` env steps."""
        while self.progress.env_steps < total_steps:
            self.step()
        return self.progress

    def close(self) -> None:
        """Close every actor's envs."""
        for actor in self.actors:
            actor.close()


def build_sync_run(config: Config, settings: DistributedConfig | None = None) -> SyncRun:
    """Actors, shards and the learner of ``config`` as ``settings`` (default: the config's
    ``distributed`` section) lays them out."""
    settings = config.distributed if settings is None else settings
    settings.validate()
    if settings.actors < 1:
        raise ValueError("a distributed run needs distributed.actors >= 1")
    config = copy.deepcopy(config)
    apply_cpu_settings(config)
    probe = make_env(config.env_id, **config.env_kwargs)
    space, actions = probe.observation_space, probe.action_space
    probe.close()
    streams = settings.actors * settings.envs_per_actor
    shards = []
    for i in range(settings.shards):
        shard_config = copy.deepcopy(config)
        shard_config.seed = config.seed + 1_000 * i
        shards.append(
            ReplayShard(
                build_replay(shard_config, space, streams, action_shape=tuple(actions.shape))
            )
        )
    agent = build_agent(config, space, actions, streams, needs_replay=False)
    learner = ShardedLearner(agent, shards, config.replay.batch_size, seed=config.seed + 17)
    prioritized = shards[0].uses_priorities
    actors = [
        ApeXActor(
            config,
            i,
            epsilon,
            num_envs=settings.envs_per_actor,
            block_size=settings.send_block,
            env_offset=i * settings.envs_per_actor,
            prioritized=prioritized,
        )
        for i, epsilon in enumerate(settings.epsilons())
    ]
    rate = RateControl(
        replay_ratio(config, settings), config.train.learning_starts, settings.lead()
    )
    return SyncRun(actors, shards, learner, rate, settings.weight_sync_period)
