"""A binary sum tree whose batch loops are compiled with numba (the optional `fast` extra).

Same interface, rules and state format as `SumTree`, so a checkpoint written with one loads
into the other. Where numpy pays a call's overhead per level, a whole 64-item query or
update here is one call of a compiled loop (``benchmarks`` times both).
"""

from __future__ import annotations

import numba
import numpy as np

from dqnlib.replay.sum_tree import SumTreeBase, check_capacity


@numba.njit(cache=True, nogil=True)
def _assign(nodes: np.ndarray, first_leaf: int, indices: np.ndarray, values: np.ndarray) -> None:
    # In order, so a repeated index keeps its last value; parents are recomputed from their
    # two children, never adjusted by deltas.
    for j in range(len(indices)):
        node = first_leaf + indices[j]
        nodes[node] = values[j]
        node //= 2
        while node >= 1:
            nodes[node] = nodes[2 * node] + nodes[2 * node + 1]
            node //= 2


@numba.njit(cache=True, nogil=True)
def _find(
    nodes: np.ndarray, first_leaf: int, targets: np.ndarray, leaves: np.ndarray, found: np.ndarray
) -> None:
    # Level by level over the whole batch: the loads of one level are independent, so their
    # cache misses overlap (one query at a time would wait for each level's load in turn).
    # Branch-free step: go right when the target reaches the left sum and the right child
    # is not empty; a random left/right branch would mispredict half the time.
    below_total = np.nextafter(nodes[1], -np.inf)
    remaining = np.minimum(np.maximum(targets, 0.0), below_total)
    leaves[:] = 1
    width = 1
    while width < first_leaf:
        for j in range(len(remaining)):
            node, target = leaves[j], remaining[j]
            left = nodes[2 * node]
            right = (target >= left) & (nodes[2 * node + 1] > 0.0)
            target -= left * right
            node = 2 * node + right
            if target >= nodes[node]:  # rounding put it at the end: stay inside the child
                target = np.nextafter(nodes[node], -np.inf)
            leaves[j], remaining[j] = node, target
        width *= 2
    for j in range(len(leaves)):
        found[j] = nodes[leaves[j]]
        leaves[j] -= first_leaf


class CompiledSumTree(SumTreeBase):
    """A binary sum tree in one array (root at 1, leaf i at `first_leaf + i`), numba loops.

    `find` descends left while the target is below the left child's sum and never enters an
    empty child, so a zero-valued leaf is never returned while the total is positive.
    `max_value` is the largest value ever written (it never decreases).

    Args:
        capacity: The number of leaves (an int >= 1).

    Raises:
        TypeError: If ``capacity`` is not an int.
        ValueError: If ``capacity`` < 1.
    """

    def __init__(self, capacity: int) -> None:
        check_capacity(capacity)
        self.capacity = int(capacity)
        self._first_leaf = 1 << max(self.capacity - 1, 1).bit_length()
        self._nodes = np.zeros(2 * self._first_leaf)
        self._leaves = self._nodes[self._first_leaf : self._first_leaf + self.capacity]
        self.max_value = 0.0

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._nodes[1])

    def assign(self, indices: np.ndarray, values: np.ndarray, top: float) -> None:
        """`update` without its checks: int64 indices in range, finite float64 values >= 0.

        Args:
            indices: int64 leaves in [0, capacity).
            values: Their new float64 values, finite and >= 0.
            top: The largest of ``values`` (updates ``max_value``).
        """
        _assign(self._nodes, self._first_leaf, indices, values)
        if top > self.max_value:
            self.max_value = top

    def find(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`find_prefix_sum` for 1-d float64 targets while total > 0; (leaves, their values).

        Args:
            targets: float64 prefix sums, ``[batch]``.
        """
        leaves, found = np.empty(len(targets), dtype=np.int64), np.empty(len(targets))
        _find(self._nodes, self._first_leaf, targets, leaves, found)
        return leaves, found

    def _rebuild(self) -> None:
        level = self._first_leaf
        while level > 1:  # each level from the one below: parent = left + right
            pairs = self._nodes[level : 2 * level].reshape(-1, 2)
            np.add(pairs[:, 0], pairs[:, 1], out=self._nodes[level // 2 : level])
            level //= 2
