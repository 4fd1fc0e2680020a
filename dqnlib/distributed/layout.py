"""What both backends build a distributed run from: the config each part gets, the spaces,
each shard's replay, each actor's settings, the learner and the rate control."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from dqnlib.builders import apply_cpu_settings, build_agent, build_replay
from dqnlib.builders.sequence import build_sequence_replay
from dqnlib.config import Config
from dqnlib.config.running import DistributedConfig
from dqnlib.distributed.learner import ShardedLearner
from dqnlib.distributed.rate import RateControl
from dqnlib.envs.make import make_env
from dqnlib.replay.protocol import Replay

#: Shard i's replay draws from seed ``config.seed + SHARD_SEED_STRIDE * i``.
SHARD_SEED_STRIDE = 1_000


def replay_ratio(config: Config, settings: DistributedConfig) -> float:
    """Updates per env step: the setting, else the single-process trainer's.

    Args:
        config: The run's config (its ``train`` section gives the default).
        settings: The run's distributed settings.

    Returns:
        ``settings.replay_ratio``, else ``train.gradient_steps / train.train_every``.
    """
    if settings.replay_ratio is not None:
        return settings.replay_ratio
    return config.train.gradient_steps / config.train.train_every


@dataclass
class Layout:
    """A distributed run's shape: ``config`` (a copy with the CPU settings applied), the
    env's spaces and ``settings``.

    Args:
        config: The config every part is built from (``of`` gives a copy, CPU settings applied).
        settings: The run's distributed settings.
        observation_space: One env's observation space.
        action_space: One env's action space.
    """

    config: Config
    settings: DistributedConfig
    observation_space: gym.Space
    action_space: gym.Space

    @classmethod
    def of(cls, config: Config, settings: DistributedConfig | None = None) -> Layout:
        """The layout of ``config`` (``settings`` default: its ``distributed`` section).

        Args:
            config: The run's config (copied, not changed).
            settings: The distributed settings; None: ``config.distributed``.

        Returns:
            The layout, with the spaces of an env made from the config (then closed).

        Raises:
            ConfigError: If a setting is invalid.
            ValueError: If ``settings.actors`` < 1.
        """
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
        """Shard ``shard``'s replay (its own seed).

        Args:
            shard: The shard's 0-based index: its seed is ``config.seed`` plus
                ``SHARD_SEED_STRIDE * shard``.

        Returns:
            A new replay of the config's (full capacity in every shard), with a stream for each
                (actor, env) of the run.
        """
        config = copy.deepcopy(self.config)
        config.seed = self.config.seed + SHARD_SEED_STRIDE * shard
        shape = tuple(self.action_space.shape or ())
        if self.recurrent:  # the shard cuts each (actor, env) stream into sequences
            return build_sequence_replay(
                config, self.observation_space, self.action_space, self.streams
            )
        return build_replay(config, self.observation_space, action_shape=shape)

    @property
    def recurrent(self) -> bool:
        """Whether the config's network is recurrent (the shards then hold sequences)."""
        return getattr(self.config.network, "recurrent", None) is not None

    @property
    def prioritized(self) -> bool:
        """Whether the shards' replay prioritizes (the actors then send priorities): asked
        of a replay of one slot per part built from the same config; never for sequences,
        which are cut in the shards."""
        if self.recurrent:  # a new sequence takes its sampler's largest priority
            return False
        tiny = copy.deepcopy(self.config)
        tiny.replay.capacity, tiny.replay.frame_storage = 1, False
        for part in tiny.replay.partitions:
            part.capacity = 1
        return bool(build_replay(tiny, self.observation_space).uses_priorities)

    def actor_kwargs(self, actor: int, codec: str) -> dict[str, Any]:
        """``ApeXActor``'s arguments for actor ``actor``, after the config.

        Args:
            actor: The actor's 0-based index.
            codec: How its blocks travel (a ``packing.choose_codec`` result).

        Returns:
            Keyword arguments: the actor's epsilon, ``envs_per_actor`` envs, ``send_block`` as
                the block size, ``actor * envs_per_actor`` as the env offset, ``prioritized``
                and ``codec``.
        """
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
        """The learner: the library's agent over ``shards``.

        Args:
            shards: The replay shards (``ReplayShard``, ``RemoteShard``: any ``ShardLike``).
            prefetch: Whether each update asks for the next batch before learning from its own.

        Returns:
            A ``ShardedLearner`` of a new agent, drawing ``train.batch_size`` rows per update.
        """
        config = self.config
        agent = build_agent(
            config, self.observation_space, self.action_space, self.streams, needs_replay=False
        )
        return ShardedLearner(
            agent, shards, config.train.batch_size, seed=config.seed + 17, prefetch=prefetch
        )

    def rate(self) -> RateControl:
        """The rate control of the run."""
        ratio = replay_ratio(self.config, self.settings)
        return RateControl(ratio, self.config.train.learning_starts, self.settings.lead())
