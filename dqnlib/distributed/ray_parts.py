"""The processes of a Ray run: an actor (the library's ``ApeXActor``) and a replay shard (a
``ReplayShard``), each a Ray actor of its own, and the learner's client of a remote shard."""

from __future__ import annotations

import copy
import dataclasses
import os
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from dqnlib.collector import EpisodeRecord
from dqnlib.config import Config
from dqnlib.distributed.actor import ApeXActor
from dqnlib.distributed.blocks import Block
from dqnlib.distributed.shard import ReplayShard
from dqnlib.replay.batch import Batch
from dqnlib.replay.protocol import Replay

#: A restarted actor (or one resumed) acts on env seeds ``INCARNATION_SEED_STRIDE`` further
#: on for each restart, so that it does not replay the episodes of its earlier life.
INCARNATION_SEED_STRIDE = 104_729


class ShardLost(RuntimeError):
    """A replay shard's process died (the shard restarts empty)."""

    def __init__(self, shard: int) -> None:
        super().__init__(f"replay shard {shard} died")
        self.shard = shard


@dataclass
class BlockHeader:
    """What the learner's process reads of a block (the transitions go to the shard)."""

    actor: int
    rows: int
    env_steps: int
    episodes: list[EpisodeRecord]
    weights_version: int
    max_abs_reward: float
    wire_bytes: int


def _one_thread() -> None:
    torch.set_num_threads(1)


class ActorProcess:
    """A Ray actor around ``ApeXActor(config, **kwargs)``."""

    def __init__(self, config: Config, kwargs: dict[str, Any], incarnation: int = 0) -> None:
        _one_thread()
        self.config, self.kwargs = config, kwargs
        self.actor = self._build(incarnation)

    def _build(self, incarnation: int) -> ApeXActor:
        config = copy.deepcopy(self.config)
        config.seed += INCARNATION_SEED_STRIDE * incarnation
        return ApeXActor(config, **self.kwargs)

    def restart(self, incarnation: int) -> int:
        """Start again with the env seeds of ``incarnation``; returns the process id."""
        self.actor.close()
        self.actor = self._build(incarnation)
        return os.getpid()

    def pid(self) -> int:
        """The process id (what a test kills)."""
        return os.getpid()

    def set_weights(self, weights: dict[str, Any], version: int) -> None:
        """Act with the learner's weights of update ``version``."""
        self.actor.set_weights(weights, version)

    def collect(self) -> tuple[BlockHeader, Block]:
        """The next block (it ends early at an episode's end, so that no finished episode
        is lost with the process), and its header for the learner's process."""
        from dqnlib.distributed.packing import wire_bytes

        block = self.actor.collect(until_episode_end=True)
        header = BlockHeader(block.actor, len(block), block.env_steps, block.episodes,
                             block.weights_version, block.max_abs_reward,
                             wire_bytes(block.transitions))  # fmt: skip
        return header, dataclasses.replace(block, episodes=[])


class ShardProcess:
    """A Ray actor around a ``ReplayShard`` of ``build()``'s replay. Each life of the
    process has its own ``generation``: priorities computed on rows of an earlier life (the
    process died and restarted empty) are ignored."""

    def __init__(self, build: Callable[[], Replay]) -> None:
        _one_thread()
        self.shard = ReplayShard(build())
        self.generation = uuid.uuid4().hex

    def pid(self) -> int:
        """The process id."""
        return os.getpid()

    def add(self, block: Block) -> tuple[int, str]:
        """Store ``block``; the shard's size and generation after it."""
        self.shard.add(block)
        return len(self.shard), self.generation

    def sample(self, count: int, step: int) -> tuple[Batch, str]:
        """``count`` rows, and the generation their indices belong to."""
        return self.shard.sample(count, step), self.generation

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray, generation: str) -> None:
        """New priorities for rows of this life (rows of an earlier life are ignored)."""
        if generation == self.generation:
            self.shard.update_priorities(indices, td_errors)

    def uses_priorities(self) -> bool:
        """Whether the replay prioritizes."""
        return self.shard.uses_priorities

    def state_dict(self) -> dict[str, Any]:
        """The shard's state (the replay and its counters)."""
        return self.shard.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> tuple[int, str]:
        """Restore ``state_dict()``; the size and generation after it."""
        self.shard.load_state_dict(state)
        self.generation = uuid.uuid4().hex
        return len(self.shard), self.generation


def writable(batch: Batch) -> Batch:
    """``batch`` with its arrays writable (Ray hands them out read-only, from shared
    memory; torch warns on those)."""
    def own(array: Any) -> Any:
        return array if array is None or array.flags.writeable else np.array(array)

    return Batch(*(own(getattr(batch, f.name)) for f in dataclasses.fields(batch)))


class RemoteShard:
    """The learner's view of shard ``index`` in another process: its last known size, and
    requests whose answers are fetched when the learner needs them."""

    def __init__(self, handle: Any, index: int, uses_priorities: bool) -> None:
        self.handle, self.index, self.uses_priorities = handle, index, uses_priorities
        self.size = 0
        self.generation = ""
        """The life of the shard process the latest batch came from."""

    def __len__(self) -> int:
        return self.size

    def lost(self) -> None:
        """The process died: it restarts empty."""
        self.size = 0

    def request(self, count: int, step: int) -> Callable[[], Batch]:
        """Ask for ``count`` rows now; the function waits for them (``ShardLost`` if the
        shard died)."""
        import ray

        ref = self.handle.sample.remote(count, step)

        def fetch() -> Batch:
            try:
                batch, generation = ray.get(ref)
            except ray.exceptions.RayActorError:
                raise ShardLost(self.index) from None
            self.generation = generation
            return writable(batch)

        return fetch

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Send new priorities for rows of the latest batch (not awaited)."""
        self.handle.update_priorities.remote(indices, td_errors, self.generation)
