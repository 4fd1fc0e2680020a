"""The learner of a distributed run: the library's agent, fed batches drawn from the replay
shards in proportion to their size, sending each shard its new priorities."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
import torch

from dqnlib.agents import DQNAgent, UpdateStats
from dqnlib.replay.batch import Batch


class ShardLike(Protocol):
    """What the learner needs of a shard (``ReplayShard`` here, a Ray shard's client)."""

    uses_priorities: bool

    def __len__(self) -> int: ...

    def request(self, count: int, step: int) -> Callable[[], Batch]:
        """Ask for ``count`` rows.

        Args:
            count: Rows to draw.
            step: The env step (a prioritized sampler's beta schedule reads it).

        Returns:
            A function that returns the batch (waiting for it, for a remote shard).
        """
        ...

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """New priorities for rows of a batch this shard gave.

        Args:
            indices: The rows' ``Batch.indices``.
            td_errors: Per-row TD errors; their absolute values are the priorities.
        """
        ...


def merge_batches(batches: Sequence[Batch]) -> Batch:
    """One batch from several (rows in order; optional fields kept only if all have them).

    Args:
        batches: The batches, in order (at least one).

    Returns:
        Their rows in one batch (a single batch as it is); ``indices`` stay each batch's own.
    """
    if len(batches) == 1:
        return batches[0]

    def join(name: str) -> np.ndarray | None:
        values = [getattr(b, name) for b in batches]
        return None if any(v is None for v in values) else np.concatenate(values)

    fields = (
        "obs",
        "action",
        "reward",
        "discount",
        "next_obs",
        "weights",
        "indices",
        "partition",
        "action_mask",
        "next_action_mask",
        "mask",
        "state",
    )
    extras = {k: np.concatenate([b.extras[k] for b in batches]) for k in batches[0].extras}
    return Batch(*(join(name) for name in fields), extras=extras)


class ShardedLearner:
    """``update()``: draw ``batch_size`` rows across ``shards`` (a multinomial split with
    each shard's share of the transitions, from a seeded generator), learn, and route the
    priorities back to the shard and slot of each row.

    Importance weights of prioritized shards are each shard's own (normalised by its own
    largest weight), as a partitioned memory's parts are.

    Args:
        agent: The learning agent; it is given batches, not a replay.
        shards: The replay shards (at least one).
        batch_size: Rows per update, over all shards.
        seed: The seed of the generator that splits each batch among the shards.
        prefetch: Whether ``update`` asks for the next batch before learning from its own.

    Raises:
        ValueError: If ``shards`` is empty.
    """

    def __init__(
        self,
        agent: DQNAgent,
        shards: Sequence[ShardLike],
        batch_size: int,
        seed: int = 0,
        prefetch: bool = False,
    ) -> None:
        if not shards:
            raise ValueError("give at least one replay shard")
        self.agent, self.shards, self.batch_size = agent, list(shards), batch_size
        self.rng = np.random.default_rng(seed)
        self.prefetch = prefetch
        self._next: list[tuple[int, Callable[[], Batch]]] | None = None

    def __len__(self) -> int:
        """Transitions held by all shards."""
        return sum(len(s) for s in self.shards)

    def split(self) -> np.ndarray:
        """Rows of the next batch per shard."""
        sizes = np.array([len(s) for s in self.shards], dtype=np.float64)
        if sizes.sum() == 0:
            raise ValueError("cannot sample: every replay shard is empty")
        return self.rng.multinomial(self.batch_size, sizes / sizes.sum())

    def request(self, step: int = 0) -> list[tuple[int, Callable[[], Batch]]]:
        """Ask the shards for the rows of the next batch (split by ``split``): per shard, a
        function that returns its rows.

        Args:
            step: The env step, for the shards' samplers.

        Returns:
            ``(shard index, fetch)`` for each shard given rows (``fetch()`` returns them).

        Raises:
            ValueError: If every shard is empty.
        """
        counts = self.split()
        return [(i, self.shards[i].request(int(c), step)) for i, c in enumerate(counts) if c]

    def discard_prefetched(self) -> None:
        """Forget the batch asked for ahead (a shard was lost, or learning stops)."""
        self._next = None

    def update(self, step: int = 0, with_stats: bool = False) -> UpdateStats | None:
        """One gradient step on a batch drawn across the shards; with ``prefetch`` the next
        batch is asked for before this one is learned from, so remote shards sample it while
        the learner trains.

        Args:
            step: The env step, for the shards' samplers (a prefetched batch was asked for with
                the previous update's).
            with_stats: Whether to read the step's stats on the host.

        Returns:
            The step's stats, or None unless ``with_stats``.

        Raises:
            ValueError: If every shard is empty.
        """
        self.agent.schedule_learning_rate(step)
        pending = self._next if self._next is not None else self.request(step)
        self._next = None
        try:
            drawn = [(i, fetch()) for i, fetch in pending]
        except BaseException:
            self.discard_prefetched()
            raise
        if self.prefetch:
            self._next = self.request(step)
        batch = merge_batches([b for _, b in drawn])
        prioritized = any(self.shards[i].uses_priorities for i, _ in drawn)
        result = self.agent.learn(self.agent.tensors(batch, weighted=prioritized), with_stats)
        if prioritized and result.priorities is not None:
            priorities = result.priorities.detach().cpu().numpy()
            start = 0
            for i, part in drawn:
                end = start + len(part.indices)
                if self.shards[i].uses_priorities:
                    self.shards[i].update_priorities(part.indices, priorities[start:end])
                start = end
        return result.stats

    def weights(self) -> dict[str, Any]:
        """Copies of the networks for the actors (online and target), on the CPU (where the
        actors act, whatever the learner's device)."""
        target = self.agent.target_network

        def on_cpu(network: torch.nn.Module) -> dict[str, torch.Tensor]:
            return {k: v.detach().to("cpu", copy=True) for k, v in network.state_dict().items()}

        return {
            "q_network": on_cpu(self.agent.q_network),
            "target_network": None if target is None else on_cpu(target),
        }

    def state_dict(self) -> dict[str, Any]:
        """The agent's state and the split's generator."""
        return {"agent": self.agent.state_dict(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.agent.load_state_dict(state["agent"])
        self.rng.bit_generator.state = state["rng"]
