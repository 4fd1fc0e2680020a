"""`Batch`: what a replay's `sample` returns (numpy arrays, leading dim batch_size)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(slots=True)
class Batch:
    """A sampled batch; every field has leading dim batch_size.

    discount = gamma^m * (1 - terminated) for the m steps summed in reward; weights are the
    importance weights (float32, ones for uniform sampling); indices go back to
    `update_priorities`. partition: the part each row came from (0 = main, i = the i-th
    partition of a `PartitionedReplay`), None for a replay of one part. action_mask and
    next_action_mask ([batch, n_actions] bool, True = allowed) are None unless the replay
    stores masks. A batch of sequences (``SequenceReplay``) has a time axis after the batch
    axis, ``mask`` (the steps trained on), ``state`` (each sequence's start state) and
    ``extras`` (``bootstrap``: each step's bootstrap slot); None/empty for transitions.

    Args:
        obs: Observations ``[batch, ...]``.
        action: Actions taken ``[batch, ...]``.
        reward: The discounted reward sums over the m steps, ``[batch]``.
        discount: gamma^m * (1 - terminated), ``[batch]``.
        next_obs: The observations m steps later, shaped as ``obs``.
        weights: float32 importance weights ``[batch]`` (ones for uniform sampling).
        indices: The rows' slots, for ``update_priorities``.
        partition: Each row's part (0 = main); None for a replay of one part.
        action_mask: ``[batch, n_actions]`` bool of allowed actions in ``obs``; None unless stored.
        next_action_mask: The same for ``next_obs``; None unless stored.
        mask: ``[batch, time]`` bool, the steps a sequence trains on; None for transitions.
        state: ``[batch, state_size]`` float32 recurrent start states; None for transitions.
        extras: Further arrays by name (sequences: ``bootstrap``); default empty.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    discount: np.ndarray
    next_obs: np.ndarray
    weights: np.ndarray
    indices: np.ndarray
    partition: np.ndarray | None = None
    action_mask: np.ndarray | None = None
    next_action_mask: np.ndarray | None = None
    mask: np.ndarray | None = None
    state: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)


def check_batch_size(batch_size: int) -> None:
    """batch_size must be an int > 0.

    Args:
        batch_size: The value checked.

    Raises:
        TypeError: If it is not an int (a bool is not).
        ValueError: If it is <= 0.
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)):
        raise TypeError(f"batch_size must be an int, got {batch_size!r}")
    if batch_size <= 0:
        raise ValueError(f"batch_size must be > 0, got {batch_size}")
