"""What both backends build a distributed run from: the config each part gets, the spaces,
each shard's replay, each actor's settings, the learner and the rate control."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from dqnlib.build import apply_cpu_settings, build_agent, build_replay
from dqnlib.config import Config
from dqnlib.distributed.learner import ShardedLearner
from dqnlib.distributed.rate import RateControl
from dqnlib.distributed.settings import DistributedConfig
from dqnlib.envs.make import make_env
from dqnlib.replay.protocol import Replay

#: Shard i's replay draws from seed ``config.seed + SHARD_SEED_STRIDE * i``.
SHARD_SEED_STRIDE = 1_000


def replay_ratio(config: Config, settings: DistributedConfig) -> float:
    """Updates per env step: the setting, else the single-process trainer's."""
    if settings.replay_ratio is not None:
        return settings.replay_ratio
    return config.train.gradient_steps / config.train.train_every


@dataclass
class Layout:
    """A distributed run's shape: ``config`` (a copy with the CPU settings applied), the
    env's spaces and ``settings``."""

    config: Config
    settings: DistributedConfig
    observation_space: gym.Space
    action_space: gym.Space

    @classmethod
    def of(cls, config: Config, settings: DistributedConfig | None = None) -> Layout:
        """The layout of ``config`` (``settings`` default: its ``distributed`` section)."""
        settings = config.distributed if settings is None else settings
        settings.validate()
        if settings.actors < 1:
            raise ValueError("a distributed run needs distributed.actors >= 1")
        config = copy.deepcopy(config)
        apply_cpu_settings(config)
        probe = make_env(config.env_id, **config.env_kwargs)
        space, actions = probe.observation_space, probe.action_space
        probe.close()
        return cls(config, settings, space, actions)

    @property
    def streams(self) -> int:
        """(actor, env) streams over the whole run."""
        return self.settings.actors * self.settings.envs_per_actor

    def replay(self, shard: int) -> Replay:
        """Shard ``shard``'s replay (its own seed)."""
        config = copy.deepcopy(self.config)
        config.seed = self.config.seed + SHARD_SEED_STRIDE * shard
        shape = tuple(self.action_space.shape or ())
        return build_replay(config, self.observation_space, self.streams, action_shape=shape)

    @property
    def prioritized(self) -> bool:
        """Whether the shards' replay prioritizes (the actors then send priorities): asked
        of a replay of one slot per part built from the same config."""
        tiny = copy.deepcopy(self.config)
        tiny.replay.capacity, tiny.replay.frame_storage = 1, False
        for part in tiny.replay.partitions:
            part.capacity = 1
        return bool(build_replay(tiny, self.observation_space, 1).uses_priorities)

    def actor_kwargs(self, actor: int, codec: str) -> dict[str, Any]:
        """``ApeXActor``'s arguments for actor ``actor``, after the config."""
        settings = self.settings
        return {
            "actor": actor,
            "epsilon": settings.epsilons()[actor],
            "num_envs": settings.envs_per_actor,
            "block_size": settings.send_block,
            "env_offset": actor * settings.envs_per_actor,
            "prioritized": self.prioritized,
            "codec": codec,
        }

    def learner(self, shards: Sequence[Any], prefetch: bool = False) -> ShardedLearner:
        """The learner: the library's agent over ``shards``."""
        config = self.config
        agent = build_agent(config, self.observation_space, self.action_space, self.streams,
                            needs_replay=False)  # fmt: skip
        return ShardedLearner(agent, shards, config.replay.batch_size, seed=config.seed + 17,
                              prefetch=prefetch)  # fmt: skip

    def rate(self) -> RateControl:
        """The rate control of the run."""
        ratio = replay_ratio(self.config, self.settings)
        return RateControl(ratio, self.config.train.learning_starts, self.settings.lead())
