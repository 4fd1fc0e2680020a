"""A replay shard: one of the library's replays (uniform, prioritized or the partitioned
memory) that takes blocks of transitions already routed and prioritized by an actor."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from dqnlib.distributed.blocks import Block
from dqnlib.distributed.packing import unpack
from dqnlib.replay.batch import Batch
from dqnlib.replay.protocol import Replay


class ReplayShard:
    """Holds ``replay``; ``add`` stores a block (in the parts its rows were routed to, with
    their initial priorities when the replay prioritizes).

    Args:
        replay: The replay to hold (a buffer or partitioned memory).

    Raises:
        TypeError: If ``replay`` is not a ``Replay``.
    """

    def __init__(self, replay: Replay) -> None:
        if not isinstance(replay, Replay):
            raise TypeError(f"a shard needs a Replay, got {type(replay).__name__}")
        self.replay = replay
        self.blocks = 0
        self.transitions = 0

    def __len__(self) -> int:
        return len(self.replay)

    @property
    def uses_priorities(self) -> bool:
        """Whether the shard's replay prioritizes."""
        return bool(self.replay.uses_priorities)

    def add(self, block: Block) -> np.ndarray:
        """Store ``block``; returns the rows it went to.

        Args:
            block: An actor's block (its arrays may be ``Packed``).

        Returns:
            int64 rows of the block's transitions, in order (empty for an empty block, which
                the counters do not count).
        """
        if not len(block):
            return np.empty(0, dtype=np.int64)
        rows = self.replay.extend(unpack(block.transitions), block.parts)
        if block.priorities is not None and self.uses_priorities:
            self.replay.update_priorities(rows, block.priorities)
        self.blocks += 1
        self.transitions += len(block)
        return rows

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """A batch from the replay (``indices`` are its rows).

        Args:
            batch_size: Rows to draw.
            step: The env step (a prioritized sampler's beta schedule reads it).

        Returns:
            The batch.
        """
        return self.replay.sample(batch_size, step)

    def request(self, count: int, step: int = 0) -> Callable[[], Batch]:
        """``sample`` now; the function returns its batch (the learner's shard protocol).

        Args:
            count: Rows to draw.
            step: The env step (a prioritized sampler's beta schedule reads it).

        Returns:
            A function that returns the batch drawn.
        """
        batch = self.sample(count, step)
        return lambda: batch

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """New priorities |td_errors| for rows ``indices`` of this shard.

        Args:
            indices: Rows of this shard (a batch's ``indices``).
            td_errors: Per-row TD errors, same shape; their absolute values are the priorities.
        """
        self.replay.update_priorities(indices, td_errors)

    def fill_levels(self) -> dict[str, int]:
        """Transitions held per part."""
        return self.replay.fill_levels()

    def state_dict(self) -> dict[str, Any]:
        """The replay and the counters."""
        return {
            "replay": self.replay.state_dict(),
            "blocks": self.blocks,
            "transitions": self.transitions,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.replay.load_state_dict(state["replay"])
        self.blocks, self.transitions = int(state["blocks"]), int(state["transitions"])
