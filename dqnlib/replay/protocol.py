"""The `Replay` protocol: what the trainer, the agent and a collector need from a replay."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dqnlib.replay.batch import Batch


@runtime_checkable
class TransitionSink(Protocol):
    """Where a collector puts completed (already n-step) transitions: one door.

    `extend(transitions)` takes the mapping the n-step accumulator emits (obs, action, reward,
    discount, next_obs, terminated, env_id, episode_start, and optional key and flags); read
    its arrays before returning (they may be views the collector reuses).
    """

    def extend(self, transitions: Mapping[str, np.ndarray]) -> Any:
        """Store completed transitions.

        Args:
            transitions: Arrays by name with one common leading length (the n-step accumulator's
                mapping).

        Returns:
            Whatever the sink reports (a replay: the slots it stored them in).
        """
        ...


@runtime_checkable
class Replay(TransitionSink, Protocol):
    """A replay memory: a `TransitionSink` that samples batches.

    `extend(transitions, parts=None)` returns each transition's row for `update_priorities`
    (`parts`: the part each was routed to where it was made, for a partitioned memory).
    `uses_priorities` declares whether `update_priorities` changes anything (a learner skips
    computing priorities when it is False); `fill_levels()` reports transitions held by part.
    """

    uses_priorities: bool

    def __len__(self) -> int: ...

    def extend(
        self, transitions: Mapping[str, np.ndarray], parts: np.ndarray | None = None
    ) -> np.ndarray:
        """Store completed transitions; their rows, in input order.

        Args:
            transitions: Arrays by name with one common leading length.
            parts: Each transition's part (0 = main) when routed already; None: the replay's own.

        Returns:
            int64 rows, in input order.
        """
        ...

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """Draw a batch.

        Args:
            batch_size: Rows to draw (> 0).
            step: The env step, for annealed samplers (PER's beta).

        Returns:
            The batch.
        """
        ...

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Give sampled rows new priorities (a replay without priorities ignores it).

        Args:
            indices: The rows' ``Batch.indices``.
            td_errors: Per-row errors; their absolute values are the priorities.
        """
        ...

    def fill_levels(self) -> dict[str, int]:
        """Transitions held, by part name (``main`` first)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """The contents, for checkpoints."""
        ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` returned.

        Args:
            state: What ``state_dict()`` returned.
        """
        ...
