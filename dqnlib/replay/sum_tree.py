"""A vectorised sum tree over non-negative leaf values (for proportional prioritisation)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


class SumTree:
    """Array-based binary tree: node 1 is the root, node i has children 2i and 2i+1.

    Leaves are a power of two >= capacity. Every operation works on whole index/value arrays and
    walks the tree level by level with numpy, never per element. `max_value` is the largest
    value ever written (it never decreases), the priority Schaul et al. give new items.
    """

    def __init__(self, capacity: int) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)):
            raise TypeError(f"capacity must be an int, got {capacity!r}")
        if capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {capacity}")
        self.capacity = int(capacity)
        self._depth = max(int(np.ceil(np.log2(self.capacity))), 0)
        self._leaves = 1 << self._depth
        self._nodes = np.zeros(2 * self._leaves, dtype=np.float64)
        self.max_value = 0.0

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._nodes[1])

    def get(self, indices: np.ndarray) -> np.ndarray:
        """Leaf values at `indices`."""
        return self._nodes[self._leaves + np.asarray(indices, dtype=np.int64)]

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
        if not np.all(np.isfinite(values)) or values.min() < 0:
            raise ValueError("values must be finite and >= 0")
        order = np.argsort(indices, kind="stable")
        ordered = indices[order]
        last = np.append(ordered[1:] != ordered[:-1], True)  # last write of each index
        nodes = ordered[last] + self._leaves
        self._nodes[nodes] = values[order[last]]
        self.max_value = max(self.max_value, float(values.max()))
        for _ in range(self._depth):  # repeated parents get the same sum: no dedupe needed
            nodes >>= 1
            self._nodes[nodes] = self._nodes[2 * nodes] + self._nodes[2 * nodes + 1]

    def find_prefix_sum(self, values: np.ndarray) -> np.ndarray:
        """For each v, the leaf i with cumsum[i-1] <= v < cumsum[i] (v clipped to [0, total)).

        Never returns a zero-valued leaf while total > 0 (float rounding near a boundary
        moves left rather than into an empty subtree).
        """
        if self.total <= 0.0:
            raise ValueError("find_prefix_sum needs total > 0")
        remaining = np.clip(np.asarray(values, dtype=np.float64), 0.0, self.total)
        nodes = np.ones(remaining.shape, dtype=np.int64)
        tree = self._nodes
        for _ in range(self._depth):
            nodes <<= 1  # left child
            left_sum = tree.take(nodes)
            right = remaining >= left_sum
            right &= tree.take(nodes + 1) > 0.0
            remaining -= left_sum * right
            nodes += right
        return nodes - self._leaves

    def state_dict(self) -> dict[str, Any]:
        """Leaf values and max_value."""
        return {"leaves": self._nodes[self._leaves :].copy(), "max_value": self.max_value}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore leaves and rebuild every internal node."""
        leaves = np.asarray(state["leaves"], dtype=np.float64)
        if leaves.shape != (self._leaves,):
            raise ValueError(f"state: {leaves.shape} leaves, expected ({self._leaves},)")
        self._nodes[self._leaves :] = leaves
        for level in range(self._depth - 1, -1, -1):
            nodes = np.arange(1 << level, 2 << level)
            self._nodes[nodes] = self._nodes[2 * nodes] + self._nodes[2 * nodes + 1]
        self.max_value = float(state["max_value"])
