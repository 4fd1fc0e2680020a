"""A vectorised wide sum tree over non-negative leaf values (for proportional prioritisation)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

#: Default branching factor: 100k leaves take 3 levels, 1M take 4 (few numpy calls a batch).
DEFAULT_ARITY = 64


class SumTree:
    """A k-ary sum tree stored level by level; every operation is vectorised over a batch.

    Level 0 holds the leaves, padded with zeros to whole blocks of `arity`; entry j of level
    l + 1 is the sum of block j of level l, padded the same way, up to a single top block.
    Each level also keeps, per block, the running sums of its entries (a sequential cumsum
    after a leading 0) followed by the largest float below the block's sum. A query then
    takes per level one `[batch, arity + 2]` gather, one comparison and one argmax, and an
    update recomputes the running sums of the touched blocks; with ceil(log_arity(capacity))
    levels a batch costs a few dozen numpy calls. Parents are recomputed from their children,
    never adjusted by deltas, so they do not drift. `max_value` is the largest value ever
    written (it never decreases), the priority Schaul et al. give new items.
    """

    def __init__(self, capacity: int, arity: int = DEFAULT_ARITY) -> None:
        for name, value, low in (("capacity", capacity, 1), ("arity", arity, 2)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise TypeError(f"{name} must be an int, got {value!r}")
            if value < low:
                raise ValueError(f"{name} must be >= {low}, got {value}")
        self.capacity, self.arity = int(capacity), int(arity)
        blocks, n = [], self.capacity
        while True:
            blocks.append(-(-n // self.arity))
            if blocks[-1] == 1:
                break
            n = blocks[-1]
        k = self.arity
        # values[l]: level l as [blocks, arity]; running[l][b] = [0, cumsum(values[l][b]),
        # below], below being the largest float under block b's sum (the clamp of a descent).
        self._values = [np.zeros((b, k)) for b in blocks]
        self._running = [np.zeros((b, k + 2)) for b in blocks]
        self._leaves = self._values[0].reshape(-1)
        self.max_value = 0.0

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._running[-1][0, -2])

    def get(self, indices: np.ndarray) -> np.ndarray:
        """Leaf values at `indices`."""
        return self._leaves.take(np.asarray(indices, dtype=np.int64))

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaves; with repeated indices the last write wins. Parents are recomputed."""
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if indices.shape != values.shape:
            raise ValueError(f"values: shape {values.shape} != indices shape {indices.shape}")
        if len(indices) == 0:
            return
        if indices.min() < 0 or indices.max() >= self.capacity:
            raise ValueError(f"indices must be in [0, {self.capacity})")
        top, low = float(values.max()), float(values.min())  # both propagate NaN
        if not (low >= 0.0 and math.isfinite(top)):
            raise ValueError("values must be finite and >= 0")
        self.assign(indices, values, top)

    def assign(self, indices: np.ndarray, values: np.ndarray, top: float) -> None:
        """`update` without its checks, for callers that checked already.

        indices: int64 in [0, capacity); values: float64, finite, >= 0, whose max is `top`.
        """
        if len(indices) > 1:  # keep only the last write of each index
            order = np.argsort(indices, kind="stable")
            ordered = indices.take(order)
            last = np.empty(len(ordered), dtype=bool)
            np.not_equal(ordered[1:], ordered[:-1], out=last[:-1])
            last[-1] = True
            indices, values = ordered[last], values.take(order[last])
        self._leaves[indices] = values
        if top > self.max_value:
            self.max_value = top
        nodes = indices
        for level in range(len(self._values)):
            nodes = nodes // self.arity
            self._refresh(level, None if len(self._values[level]) <= len(nodes) else nodes)

    def _refresh(self, level: int, blocks: np.ndarray | None) -> None:
        """Recompute the running sums of `blocks` of `level` (None: all) and their parents."""
        values = self._values[level] if blocks is None else self._values[level].take(blocks, 0)
        running = values.cumsum(axis=1)
        sums = running[:, -1]
        where = slice(len(sums)) if blocks is None else blocks
        self._running[level][where, 1:-1] = running
        self._running[level][where, -1] = np.nextafter(sums, -np.inf)
        if level + 1 < len(self._values):
            self._values[level + 1].reshape(-1)[where] = sums

    def find_prefix_sum(self, values: np.ndarray) -> np.ndarray:
        """For each v, the leaf i with cumsum[i-1] <= v < cumsum[i] (v clipped to [0, total]).

        Never returns a zero-valued leaf while total > 0: where v reaches a block's sum (v at
        the total, or float rounding near a boundary) the descent takes the block's last
        non-zero child rather than step into an empty one.
        """
        if self.total <= 0.0:
            raise ValueError("find_prefix_sum needs total > 0")
        remaining = np.maximum(np.asarray(values, dtype=np.float64).reshape(-1), 0.0)
        nodes = np.zeros(len(remaining), dtype=np.int64)
        flat = np.arange(len(remaining)) * (self.arity + 2)
        for running in reversed(self._running):
            rows = running.take(nodes, axis=0)  # [batch, arity + 2]: 0, running sums, below
            target = np.minimum(remaining, rows[:, -1])
            child = (rows[:, 1:-1] > target[:, None]).argmax(axis=1)  # first sum above target
            remaining = target - rows.reshape(-1).take(flat + child)  # >= 0: exact prefix
            nodes = nodes * self.arity + child
        return nodes.reshape(np.shape(values))

    def state_dict(self) -> dict[str, Any]:
        """Leaf values (`capacity` of them, whatever the arity) and max_value."""
        return {"leaves": self._leaves[: self.capacity].copy(), "max_value": self.max_value}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore leaves and rebuild every internal node."""
        leaves = np.asarray(state["leaves"], dtype=np.float64)
        if leaves.shape != (self.capacity,):
            raise ValueError(f"state: {leaves.shape} leaves, expected ({self.capacity},)")
        self._leaves[: self.capacity] = leaves
        for level in range(len(self._values)):
            self._refresh(level, None)
        self.max_value = float(state["max_value"])
