"""The `Replay` protocol: what the trainer, the agent and a collector need from a replay."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dqnlib.replay.batch import Batch


@runtime_checkable
class TransitionSink(Protocol):
    """Where a collector puts completed (already n-step) transitions.

    `extend(transitions)` takes the dict the n-step accumulator emits (obs, action, reward,
    discount, next_obs, terminated, env_id, episode_start, and optional key and flags).
    `accepts_rows` declares `add_rows(rows)`, a faster path for plain transitions (no key,
    no flags; each row `(obs, action, reward, discount, next_obs)`) that a single-env
    collector uses.
    """

    accepts_rows: bool

    def extend(self, transitions: Mapping[str, np.ndarray]) -> None:
        """Store completed transitions.

        Args:
            transitions: Arrays by name with one common leading length (the n-step accumulator's
                dict).
        """
        ...


@runtime_checkable
class Replay(TransitionSink, Protocol):
    """A replay memory: a `TransitionSink` that samples batches.

    `uses_priorities` declares whether `update_priorities` changes anything (a learner skips
    computing priorities when it is False); `fill_levels()` reports transitions held by part.
    """

    uses_priorities: bool

    def __len__(self) -> int: ...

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
