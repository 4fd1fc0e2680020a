"""A vectorised wide sum tree over non-negative leaf values (for proportional prioritisation)."""

from __future__ import annotations

import importlib.util
import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import numpy as np

#: Default branching factor: 100k leaves are 3,125 blocks under a top of 3,136 entries (one
#: level to descend), 1M leaves take two; a query's running sums stay short rows.
DEFAULT_ARITY = 32

#: A level of at most this many entries is the top: it keeps a prefix sum over all its entries.
TOP_SIZE = 4096


class SumTreeBase(ABC):
    """What every sum tree shares: checked updates, leaf reads, prefix queries, the state format.

    A tree keeps `capacity`, `max_value` (the largest value ever written) and `_leaves` (a
    view of its leaf values, at least `capacity` long), and implements `total`, `assign`,
    `find` and `_rebuild` (every internal node from the leaves). The state is the leaves and
    `max_value` only, so any tree restores what any other saved.
    """

    capacity: int
    max_value: float
    _leaves: np.ndarray

    @property
    @abstractmethod
    def total(self) -> float:
        """Sum of all leaves."""

    @abstractmethod
    def assign(self, indices: np.ndarray, values: np.ndarray, top: float) -> None:
        """`update` without its checks: int64 indices in range, finite float64 values >= 0
        whose max is `top`.

        Args:
            indices: int64 leaves in [0, capacity).
            values: Their new float64 values, finite and >= 0.
            top: The largest of ``values`` (updates ``max_value``).
        """

    @abstractmethod
    def find(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`find_prefix_sum` for 1-d float64 targets >= 0 (may be overwritten) while
        total > 0; returns the leaves found and their values.

        Args:
            targets: float64 prefix sums to look up, ``[batch]`` (may be overwritten).

        Returns:
            The int64 leaves found and their values, each ``[batch]``.
        """

    @abstractmethod
    def _rebuild(self) -> None:
        """Recompute every internal node from the leaves."""

    def get(self, indices: np.ndarray) -> np.ndarray:
        """Leaf values at `indices`.

        Args:
            indices: Leaves in [0, capacity).

        Returns:
            float64 values.
        """
        return self._leaves.take(np.asarray(indices, dtype=np.int64))

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaves; with repeated indices the last write wins. Parents are recomputed.

        Raises ValueError when the shapes differ, an index is outside [0, capacity), or a
        value is negative or not finite.

        Args:
            indices: Leaves in [0, capacity) (flattened).
            values: Their new values, finite and >= 0, same shape.

        Raises:
            ValueError: If the shapes differ, an index is out of range, or a value is negative or
                not finite.
        """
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

    def find_prefix_sum(self, values: np.ndarray) -> np.ndarray:
        """For each v, the leaf i with cumsum[i-1] <= v < cumsum[i] (v clipped to [0, total]).

        Never returns a zero-valued leaf while total > 0.

        Args:
            values: Prefix sums to look up, any shape.

        Returns:
            The int64 leaves found, ``values``' shape.

        Raises:
            ValueError: If the total is 0.
        """
        if self.total <= 0.0:
            raise ValueError("find_prefix_sum needs total > 0")
        targets = np.maximum(np.asarray(values, dtype=np.float64).reshape(-1), 0.0)
        return self.find(targets)[0].reshape(np.shape(values))

    def state_dict(self) -> dict[str, Any]:
        """Leaf values (`capacity` of them, whatever the layout) and max_value."""
        return {"leaves": self._leaves[: self.capacity].copy(), "max_value": self.max_value}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore leaves and rebuild every internal node.

        Args:
            state: What ``state_dict()`` returned (by any tree of the same capacity).

        Raises:
            ValueError: If the number of leaves differs from ``capacity``.
        """
        leaves = np.asarray(state["leaves"], dtype=np.float64)
        if leaves.shape != (self.capacity,):
            raise ValueError(f"state: {leaves.shape} leaves, expected ({self.capacity},)")
        self._leaves[: self.capacity] = leaves
        self._rebuild()
        self.max_value = float(state["max_value"])


class SumTree(SumTreeBase):
    """A k-ary sum tree stored level by level; every operation is vectorised over a batch.

    Level 0 holds the leaves, padded with zeros to whole blocks of `arity`; entry j of level
    l + 1 is the sum of block j of level l, padded the same way, until a level has at most
    `top_size` entries (or is one block). That top level also keeps the running sums over all
    its entries (recomputed lazily, at the first query after an update), so a query starts
    with one `searchsorted` for the whole batch; it then descends one level at a time: a
    `[batch, arity]` gather, its running sums along each row, one comparison and one argmax.
    An update recomputes the sums of the touched blocks. Parents are recomputed from their
    children, never adjusted by deltas, so they do not drift. `max_value` is the largest value
    ever written (it never decreases), the priority Schaul et al. give new items.

    Args:
        capacity: The number of leaves (an int >= 1).
        arity: The branching factor (an int >= 2); default ``DEFAULT_ARITY`` (32).
        top_size: The most entries of the top level (an int >= 1); default ``TOP_SIZE`` (4096).

    Raises:
        TypeError: If a size is not an int.
        ValueError: If a size is below its minimum.
    """

    def __init__(self, capacity: int, arity: int = DEFAULT_ARITY, top_size: int = TOP_SIZE) -> None:
        for name, value, low in (("arity", arity, 2), ("top_size", top_size, 1)):
            _check_int(name, value, low)
        check_capacity(capacity)
        self.capacity, self.arity = int(capacity), int(arity)
        k, n = self.arity, self.capacity
        # values[l]: level l as [blocks, arity]; the top is the first level of one block or
        # of at most top_size entries.
        self._values = [np.zeros((-(-n // k), k))]
        while len(self._values[-1]) > 1 and self._values[-1].size > top_size:
            self._values.append(np.zeros((-(-len(self._values[-1]) // k), k)))
        # Running sums along a block are one matmul with this upper-triangular matrix of ones:
        # BLAS does a [batch, arity] block in a third of `np.add.accumulate(axis=1)`'s time.
        self._triangle = np.triu(np.ones((k, k)))
        self._ones = np.ones(k)
        self._leaves = self._values[0].reshape(-1)
        self._top = self._values[-1].reshape(-1)
        self._prefix = np.zeros(self._top.size + 1)  # [0, running sums of the top level]
        self._inclusive = self._prefix[1:]
        self._stale = False  # the top's running sums wait for the next query
        self._below_total = -math.inf  # the largest float under the total (the query clamp)
        self.max_value = 0.0

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        if self._stale:
            self._refresh_top()
        return float(self._prefix[-1])

    def assign(self, indices: np.ndarray, values: np.ndarray, top: float) -> None:
        """`update` without its checks, for callers that checked already.

        indices: int64 in [0, capacity); values: float64, finite, >= 0, whose max is `top`.

        Args:
            indices: int64 leaves in [0, capacity).
            values: Their new float64 values, finite and >= 0.
            top: The largest of ``values``.
        """
        if len(indices) > 1:
            indices, values = _last_writes(indices, values)
        self._leaves[indices] = values
        if top > self.max_value:
            self.max_value = top
        k, nodes = self.arity, indices
        for level in range(len(self._values) - 1):
            nodes = nodes // k
            below, above = self._values[level], self._values[level + 1].reshape(-1)
            if len(nodes) >= len(below):  # cheaper to redo the whole level
                np.add.reduce(below, axis=1, out=above[: len(below)])
            else:
                above[nodes] = below.take(nodes, axis=0) @ self._ones
        self._stale = True

    def _refresh_top(self) -> None:
        # Running sums within each block of the top, then each block's offset: the sum of the
        # blocks before it. Both steps are monotone in float, so zero entries repeat a sum.
        inclusive = self._inclusive.reshape(self._values[-1].shape)
        np.matmul(self._values[-1], self._triangle, out=inclusive)
        if len(inclusive) > 1:
            inclusive[1:] += np.add.accumulate(inclusive[:-1, -1])[:, None]
        self._below_total = math.nextafter(float(self._prefix[-1]), -math.inf)
        self._stale = False

    def find(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`find_prefix_sum` for 1-d float64 targets >= 0 (overwritten) while total > 0.

        Returns the leaves found and their values.

        Args:
            targets: float64 prefix sums >= 0, ``[batch]`` (overwritten).
        """
        if self._stale:
            self._refresh_top()
        np.minimum(targets, self._below_total, out=targets)
        nodes = self._inclusive.searchsorted(targets, side="right")
        remaining = np.subtract(targets, self._prefix.take(nodes), out=targets)  # >= 0
        k, last = self.arity, len(self._values) - 2
        flat = np.arange(len(targets)) * k if last > 0 else None
        for level in range(last, -1, -1):
            rows = self._values[level].take(nodes, axis=0)  # [batch, arity]
            running = rows @ self._triangle  # running sums along each row
            # Below the block's sum (as summed here), so the first sum above it is a non-zero
            # child even where rounding put the target at or past the end of the block.
            np.minimum(remaining, np.nextafter(running[:, -1], -np.inf), out=remaining)
            child = (running > remaining[:, None]).argmax(axis=1)
            if level:
                at = flat + child
                remaining -= running.reshape(-1).take(at) - rows.reshape(-1).take(at)
            nodes = nodes * k + child
        return nodes, self._leaves.take(nodes)

    def _rebuild(self) -> None:
        for level in range(len(self._values) - 1):
            below = self._values[level]
            np.add.reduce(below, axis=1, out=self._values[level + 1].reshape(-1)[: len(below)])
        self._stale = True


def _check_int(name: str, value: int, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < low:
        raise ValueError(f"{name} must be >= {low}, got {value}")


def check_capacity(capacity: int) -> None:
    """A tree's capacity must be an int >= 1.

    Args:
        capacity: The value checked.

    Raises:
        TypeError: If it is not an int.
        ValueError: If it is < 1.
    """
    _check_int("capacity", capacity, 1)


def sum_tree_backend(backend: str = "auto") -> type:
    """The sum tree class for `backend`: "numpy" (`SumTree`), "numba" (`CompiledSumTree`,
    needs the `fast` extra) or "auto" (numba when it is installed, else numpy).

    Args:
        backend: "auto", "numpy" or "numba".

    Returns:
        ``SumTree`` or ``CompiledSumTree``.

    Raises:
        ValueError: If ``backend`` is unknown.
        ImportError: If ``backend`` is "numba" and numba is not installed.
    """
    if backend == "numpy":
        return SumTree
    if backend not in ("auto", "numba"):
        raise ValueError(f"sum tree backend must be 'auto', 'numpy' or 'numba', got {backend!r}")
    if importlib.util.find_spec("numba") is None:
        if backend == "numba":
            raise ImportError("the numba sum tree needs numba: pip install 'dqnlib[fast]'")
        return SumTree
    from dqnlib.replay.compiled_sum_tree import CompiledSumTree

    return CompiledSumTree


def _last_writes(indices: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop all but the last write of each index (fancy assignment does not promise an order).

    Increasing indices (what stratified sampling returns) need one comparison, and nothing
    more when they are distinct.
    """
    steps = indices[1:] - indices[:-1]
    low = np.minimum.reduce(steps)
    if low > 0:
        return indices, values
    if low == 0:  # sorted, with repeats next to each other
        last = np.empty(len(indices), dtype=bool)
        np.not_equal(steps, 0, out=last[:-1])
    else:
        order = np.argsort(indices, kind="stable")
        indices, values = indices.take(order), values.take(order)
        last = np.empty(len(indices), dtype=bool)
        np.not_equal(indices[1:], indices[:-1], out=last[:-1])
    last[-1] = True
    return indices[last], values[last]
