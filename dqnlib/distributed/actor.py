"""An Ape-X actor: the library's collector over its own vector env, acting with a fixed
epsilon and the learner's latest weights, sending blocks of n-step transitions with
priorities computed from its own copy of the networks (worker-side prioritization)."""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np
import torch

from dqnlib.agents import tensor_batch
from dqnlib.builders import build_actor, build_collector, build_router, build_update_rule
from dqnlib.config import Config, ExplorationConfig
from dqnlib.distributed.blocks import Block, BlockSink
from dqnlib.distributed.packing import pack
from dqnlib.envs.make import make_vec_env
from dqnlib.episodes import EpisodeRecord
from dqnlib.replay.batch import Batch

#: Env seeds of actor i start at ``config.seed + ACTOR_SEED_STRIDE * (i + 1)``.
ACTOR_SEED_STRIDE = 7_919


def actor_config(config: Config, actor: int, epsilon: float) -> Config:
    """The config an actor acts with: its own seed, a constant ``epsilon`` (a registered
    exploration part is kept as it is, e.g. NoisyNets with epsilon 0), and the CPU (the
    learner alone takes ``config.device``: a Ray actor is given no GPU).

    Args:
        config: The run's config (copied, not changed).
        actor: The actor's 0-based index: its env seeds start at ``config.seed`` plus
            ``ACTOR_SEED_STRIDE * (actor + 1)``.
        epsilon: The constant epsilon of an ``ExplorationConfig`` exploration.

    Returns:
        A copy of ``config`` with the actor's seed, exploration and device.
    """
    config = copy.deepcopy(config)
    config.seed = config.seed + ACTOR_SEED_STRIDE * (actor + 1)
    config.device = "cpu"
    if isinstance(config.exploration, ExplorationConfig):
        config.exploration = dataclasses.replace(
            config.exploration, eps_start=epsilon, eps_end=epsilon, eps_steps=1
        )
    return config


class ApeXActor:
    """Actor ``actor`` of a distributed run: steps ``num_envs`` envs with epsilon
    ``epsilon``; ``collect()`` returns the next ``Block`` of at least ``block_size``
    transitions. ``env_offset`` shifts the transitions' ``env_id`` so that every (actor, env)
    is its own stream in a shard (the frame-deduplicating storage needs that); ``codec``
    (see ``packing.choose_codec``) compresses the block's large arrays.

    Args:
        config: The run's config; the actor acts with ``actor_config(config, actor, epsilon)``.
        actor: The actor's 0-based index (its seeds; ``Block.actor`` and its episodes' ``actor``).
        epsilon: The actor's constant exploration epsilon.
        num_envs: Envs in the actor's vector env (stepped in this process, one after another).
        block_size: The fewest transitions a block holds (unless ``collect`` ends it early).
        env_offset: Added to the transitions' ``env_id`` (0: unchanged).
        prioritized: Whether blocks carry priorities: |TD error| under the actor's networks.
        codec: "none", "lz4" or "lz4-uint8" (see ``packing.choose_codec``).
    """

    def __init__(
        self,
        config: Config,
        actor: int,
        epsilon: float,
        *,
        num_envs: int = 1,
        block_size: int = 50,
        env_offset: int = 0,
        prioritized: bool = False,
        codec: str = "none",
    ) -> None:
        self.actor, self.epsilon, self.block_size = actor, epsilon, block_size
        self.env_offset, self.prioritized, self.codec = env_offset, prioritized, codec
        self.config = actor_config(config, actor, epsilon)
        self.env = make_vec_env(
            self.config.env_id,
            num_envs,
            vector="sync",
            imports=self.config.imports,
            **self.config.env_kwargs,
        )
        space, actions = self.env.single_observation_space, self.env.single_action_space
        self.agent = build_actor(self.config, space, actions)
        self.rule = build_update_rule(copy.deepcopy(self.config)) if prioritized else None
        self.target = copy.deepcopy(self.agent.q_network).requires_grad_(False)
        self.router = build_router(self.config)  # the shards' routes, run where steps are made
        self.sink = BlockSink()
        self.collector = build_collector(self.config, self.env, self.agent, self.sink)
        self.weights_version = 0
        self._episodes: list[EpisodeRecord] = []
        self._max_abs_reward = 0.0

    @property
    def at_episode_boundary(self) -> bool:
        """Whether every env's episode ended on the last step: a state saved then resumes
        exactly (finished envs are reset at the start of the next ``collect``)."""
        return self.collector.at_episode_boundary

    def set_weights(self, weights: dict[str, Any], version: int) -> None:
        """Act (and prioritize) with the learner's networks of update ``version``.

        Args:
            weights: ``ShardedLearner.weights()``: the ``q_network`` state dict and the
                ``target_network`` one (None: the online network's serve as target).
            version: The learner's update count the weights are of (the blocks'
                ``weights_version`` from now on).
        """
        self.agent.q_network.load_state_dict(weights["q_network"])
        self.target.load_state_dict(weights.get("target_network") or weights["q_network"])
        self.weights_version = version

    def collect(self, until_episode_end: bool = False) -> Block:
        """Step until ``block_size`` transitions are complete, or (``until_episode_end``)
        until an episode ends if that comes first, so that no finished episode waits in an
        actor that may die; the block of them.

        Args:
            until_episode_end: Whether to stop after the first step on which an episode ends,
                if that comes before ``block_size`` transitions.

        Returns:
            The block: the transitions completed (``block_size`` or more, fewer if it ended
                early; packed with ``codec``), the env steps taken, priorities if
                ``prioritized``, each row's part with partitions, and the episodes that ended
                (their ``extra`` gains ``actor`` and ``weights_version``).
        """
        start = self.collector.step_count
        while self.sink.count < self.block_size and not (until_episode_end and self._episodes):
            self.collector.start()  # first use, or reset the envs the last step finished
            outcome = self.collector.step()
            self._max_abs_reward = max(self._max_abs_reward, outcome.max_abs_reward)
            for record in outcome.episodes:
                version = self.weights_version
                extra = {**record.extra, "actor": self.actor, "weights_version": version}
                self._episodes.append(dataclasses.replace(record, extra=extra))
        transitions = self.sink.take()
        if "env_id" in transitions and self.env_offset:
            transitions["env_id"] = transitions["env_id"] + self.env_offset
        episodes, self._episodes = self._episodes, []
        reward, self._max_abs_reward = self._max_abs_reward, 0.0
        return Block(
            self.actor,
            pack(transitions, self.codec),
            self.collector.step_count - start,
            priorities=self.priorities(transitions) if self.prioritized else None,
            parts=None if self.router is None else self.router.route(transitions),
            episodes=episodes,
            weights_version=self.weights_version,
            max_abs_reward=reward,
        )

    def priorities(self, transitions: dict[str, np.ndarray]) -> np.ndarray:
        """|TD error| of each transition under the actor's copy of the networks.

        Args:
            transitions: Unpacked transitions as the n-step accumulator emits them (``obs``,
                ``action``, ``reward``, ``discount``, ``next_obs``, ...); a prioritized actor only.

        Returns:
            float64 priorities, ``[rows]``.
        """
        assert self.rule is not None
        count = len(transitions["obs"])
        batch = Batch(
            transitions["obs"],
            transitions["action"],
            transitions["reward"],
            transitions["discount"],
            transitions["next_obs"],
            np.ones(count, dtype=np.float32),
            np.arange(count),
        )
        with torch.no_grad():
            tensors = tensor_batch(batch, self.agent.device, weighted=False)
            values = self.rule.priorities(self.agent.q_network, self.target, tensors)
        return values.abs().cpu().numpy().astype(np.float64)

    def state_dict(self) -> dict[str, Any]:
        """The collector (envs' random state, pending n-step windows, episode counters), the
        exploration's generator and the weight version."""
        exploration = self.agent.exploration
        return {
            "collector": self.collector.state_dict(),
            "exploration": exploration.state_dict() if exploration else None,
            "weights_version": self.weights_version,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()`` (an env caught mid-episode starts anew).

        Args:
            state: What ``state_dict()`` returned.
        """
        self.collector.load_state_dict(state["collector"])
        if self.agent.exploration is not None and state["exploration"] is not None:
            self.agent.exploration.load_state_dict(state["exploration"])
        self.weights_version = int(state["weights_version"])

    def close(self) -> None:
        """Close the actor's envs."""
        self.env.close()
