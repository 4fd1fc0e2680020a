"""What actors send to replay shards: blocks of n-step transitions with their priorities."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from dqnlib.distributed.packing import Packed
from dqnlib.episodes import EpisodeRecord


@dataclass
class Block:
    """Transitions of one actor (as the n-step accumulator emits them: ``obs``, ``action``,
    ``reward``, ``discount``, ``next_obs``, ...), with per-row initial ``priorities`` (None:
    the shard's sampler gives its own), per-row ``parts`` (the partition each row was routed
    to on the actor; None: one part), the env steps they took, the episodes that ended, and
    the weight version the actor acted with. Large arrays may travel ``Packed``
    (compressed); the shard unpacks them.

    Args:
        actor: The 0-based index of the actor that made the block.
        transitions: Arrays by name with one row per transition, each an array or ``Packed``.
        env_steps: Env steps the actor took for the block, summed over its envs.
        priorities: Each row's initial priority ``[rows]``; None: the shard's sampler gives its own.
        parts: Each row's int64 part ``[rows]`` (0 = main); None: one part.
        episodes: The episodes that ended while the block was collected.
        weights_version: The learner's update count of the weights the actor acted with.
        max_abs_reward: The largest |reward| of the block's env steps.
    """

    actor: int
    transitions: dict[str, np.ndarray | Packed]
    env_steps: int
    priorities: np.ndarray | None = None
    parts: np.ndarray | None = None
    episodes: list[EpisodeRecord] = field(default_factory=list)
    weights_version: int = 0
    max_abs_reward: float = 0.0
    """The largest |reward| of the block's env steps (the divergence guard's scale)."""

    def __len__(self) -> int:
        return len(self.transitions["reward"]) if self.transitions else 0


class BlockSink:
    """A collector's sink that keeps the completed transitions until ``take``."""

    def __init__(self) -> None:
        self._pieces: list[dict[str, np.ndarray]] = []
        self.count = 0

    def extend(self, transitions: Mapping[str, np.ndarray]) -> None:
        """Keep completed transitions (copies) until ``take``.

        Args:
            transitions: Arrays by name with one common leading length (``obs`` among them).
        """
        self._pieces.append({k: np.array(v) for k, v in transitions.items()})  # own copies
        self.count += len(transitions["obs"])

    def take(self) -> dict[str, np.ndarray]:
        """Everything gathered since the last ``take``, as one dict of arrays (empty: {})."""
        pieces, self._pieces, self.count = self._pieces, [], 0
        return concat(pieces)


def concat(pieces: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One dict of arrays from several with the same keys.

    Args:
        pieces: Dicts of arrays with the same keys, in order.

    Returns:
        Each key's arrays concatenated along the first axis (a single piece's arrays as they
            are; {} for no pieces).
    """
    if not pieces:
        return {}
    if len(pieces) == 1:
        return dict(pieces[0])
    return {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
