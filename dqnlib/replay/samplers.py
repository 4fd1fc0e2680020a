"""Which stored slots a batch uses: the `Sampler` protocol, uniform and prioritized samplers."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from dqnlib.replay.sum_tree import sum_tree_backend
from dqnlib.schedules import Constant, Linear

RandomSource = int | np.random.Generator | None

#: Default PER beta: annealed from 0.4 to 1.0 over the first 100k steps (Schaul et al. 2016).
DEFAULT_BETA = Linear(0.4, 1.0, 100_000)


@runtime_checkable
class Sampler(Protocol):
    """Chooses slots of a storage and their importance weights.

    `on_add(indices)`: these slots were (re)written. `sample(size, batch_size, step)`: draw
    `batch_size` slots from [0, size) and return (int64 indices, float32 weights).
    `update_priorities(indices, priorities)`: non-negative priorities (e.g. |td error|) for
    sampled slots; samplers without priorities ignore it.

    Declared capabilities: `uses_priorities` (False: `update_priorities` changes nothing, so
    learners skip computing priorities); `uniform` (True: every stored slot is equally likely
    and `on_add` is ignored, so a replay may skip telling it about adds and a
    `PartitionedReplay` may draw its part in one shared vectorised draw instead of calling it).
    """

    uses_priorities: bool
    uniform: bool

    def on_add(self, indices: np.ndarray) -> None:
        """Hear that slots were (re)written.

        Args:
            indices: The slots written, int64.
        """
        ...

    def sample(self, size: int, batch_size: int, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Draw slots and their importance weights.

        Args:
            size: The number of filled slots; draws are from [0, size).
            batch_size: Slots to draw.
            step: The env step, for annealed weights.

        Returns:
            int64 indices and float32 weights, each ``[batch_size]``.
        """
        ...

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Set the priorities of sampled slots.

        Args:
            indices: The slots.
            priorities: Non-negative priorities, same shape.
        """
        ...

    def state_dict(self) -> dict[str, Any]:
        """The sampler's state, for checkpoints."""
        ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` returned.

        Args:
            state: What ``state_dict()`` returned.
        """
        ...


def make_rng(seed: RandomSource) -> np.random.Generator:
    """A Generator from a seed, None (fresh entropy) or an existing Generator (used as is).

    Args:
        seed: An int seed, None or a Generator.

    Returns:
        The generator.

    Raises:
        TypeError: If ``seed`` is of another type.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise TypeError(f"seed must be an int, a numpy Generator or None, got {seed!r}")
    return np.random.default_rng(seed)


class UniformSampler:
    """Every stored slot equally likely, with replacement; weights are all ones.

    It declares ``uniform``: a ``PartitionedReplay`` draws its part in one shared draw and
    never calls its ``sample``. A subclass that samples otherwise must set ``uniform = False``.

    Args:
        seed: A seed, None (fresh entropy) or a Generator used as is.

    Raises:
        TypeError: If ``seed`` is not an int, a Generator or None.
    """

    uses_priorities = False
    uniform = True

    def __init__(self, seed: RandomSource = None) -> None:
        self._rng = make_rng(seed)

    def draw(self, bounds: np.ndarray | int, size: int) -> np.ndarray:
        """`size` integers, item i uniform in [0, bounds[i]) (bounds may be one int).

        One vectorised draw: floor(u * bound) with u a float64 in [0, 1), whose bias is below
        bound / 2**53.

        Args:
            bounds: The exclusive upper bound of each item, ``[size]``, or one int for all.
            size: How many integers.

        Returns:
            int64 integers ``[size]``.
        """
        return (self._rng.random(size) * bounds).astype(np.int64)

    def on_add(self, indices: np.ndarray) -> None:
        """Nothing to track.

        Args:
            indices: Ignored.
        """

    def sample(self, size: int, batch_size: int, step: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """`batch_size` slots uniform in [0, size).

        Args:
            size: The number of filled slots.
            batch_size: Slots to draw.
            step: Ignored.

        Returns:
            int64 indices ``[batch_size]`` and float32 weights of ones.
        """
        return self.draw(size, batch_size), np.ones(batch_size, dtype=np.float32)

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Uniform sampling has no priorities.

        Args:
            indices: Ignored.
            priorities: Ignored.
        """

    def state_dict(self) -> dict[str, Any]:
        """The generator state."""
        return {"rng": self._rng.bit_generator.state}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore the generator state.

        Args:
            state: What ``state_dict()`` returned.
        """
        self._rng.bit_generator.state = state["rng"]


class PrioritizedSampler:
    """Proportional prioritized replay (Schaul et al. 2016).

    Slot i is drawn with P(i) = p_i^alpha / sum_k p_k^alpha where p_i = priority + eps; new
    slots get the largest p^alpha seen so far (1.0 before any update). The batch is stratified:
    one draw from each of `batch_size` equal segments of the total. Importance weights are
    w_i = (N * P(i))^-beta, normalised by the largest weight IN THE BATCH (so max w = 1), with
    N = size and beta = beta(step). The sum tree grows to fit the largest slot seen.
    `backend` picks the tree (`sum_tree_backend`): "auto" compiles it with numba when the
    `fast` extra is installed. Both trees save the same state; their sums round differently,
    so a draw that lands within rounding of a boundary can pick the neighbouring slot.

    Args:
        alpha: The priority exponent (finite, >= 0; 0 samples uniformly).
        beta: The importance-weight exponent: a float or a schedule of the env step; default linear
            from 0.4 to 1.0 over 100k steps (``DEFAULT_BETA``).
        eps: Added to every priority (finite, >= 0), so that no slot gets probability 0.
        seed: A seed, None (fresh entropy) or a Generator used as is.
        backend: The sum tree, "auto", "numpy" or "numba" (``sum_tree_backend``).

    Raises:
        ValueError: If ``alpha`` or ``eps`` is negative or not finite, or ``backend`` is unknown.
        TypeError: If ``beta`` is neither a number nor callable, or ``seed`` has the wrong type.
        ImportError: If ``backend`` is "numba" and numba is not installed.
    """

    uses_priorities = True
    uniform = False

    def __init__(
        self,
        alpha: float = 0.6,
        beta: float | Callable[[int], float] = DEFAULT_BETA,
        eps: float = 1e-6,
        seed: RandomSource = None,
        backend: str = "auto",
    ) -> None:
        if not (np.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"alpha must be finite and >= 0, got {alpha!r}")
        if not (np.isfinite(eps) and eps >= 0):
            raise ValueError(f"eps must be finite and >= 0, got {eps!r}")
        if isinstance(beta, (int, float)) and not isinstance(beta, bool):
            beta = Constant(float(beta))
        if not callable(beta):
            raise TypeError(f"beta must be a float or a schedule step -> float, got {beta!r}")
        self.alpha, self.eps, self.beta = float(alpha), float(eps), beta
        self._rng = make_rng(seed)
        self._tree_class = sum_tree_backend(backend)
        self._tree = self._tree_class(1)
        self._tree.max_value = 1.0
        self._seen = 0  # 1 + largest slot added
        self._starts = np.zeros(0)

    def on_add(self, indices: np.ndarray) -> None:
        """New or overwritten slots get the max priority seen so far.

        Args:
            indices: The slots written.
        """
        indices = np.asarray(indices, dtype=np.int64)
        if len(indices) == 0:
            return
        top = int(indices.max())
        if top >= self._tree.capacity:
            self._grow(top + 1)
        self._seen = max(self._seen, top + 1)
        self._tree.update(indices, np.full(len(indices), self._tree.max_value))

    def _grow(self, needed: int) -> None:
        old = self._tree
        self._tree = self._tree_class(max(needed, 2 * old.capacity))
        self._tree.update(np.arange(old.capacity), old.get(np.arange(old.capacity)))
        self._tree.max_value = old.max_value

    def sample(self, size: int, batch_size: int, step: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Stratified proportional draw from slots [0, size); returns (indices, weights).

        Args:
            size: The number of filled slots (at most the slots added).
            batch_size: Slots to draw.
            step: The env step, for the beta schedule.

        Returns:
            int64 indices and float32 weights (max 1), each ``[batch_size]``.

        Raises:
            ValueError: If ``size`` exceeds the slots added, beta is negative or not finite, or
                every priority is 0.
        """
        if size > self._seen:
            raise ValueError(f"size {size} exceeds the {self._seen} slots added to the sampler")
        beta = float(self.beta(step))
        if not (math.isfinite(beta) and beta >= 0):
            raise ValueError(f"beta must be finite and >= 0, got {beta!r} at step {step}")
        tree = self._tree
        total = tree.total
        if not total > 0.0:
            raise ValueError("cannot sample: every priority is 0 (give eps > 0)")
        targets = self._rng.random(batch_size)
        targets += self._strata(batch_size)
        targets *= total / batch_size
        indices, p = tree.find(targets)
        # (N P_i)^-beta / max_j (N P_j)^-beta = (p_min / p_i)^beta: N and the total cancel.
        weights = np.divide(np.minimum.reduce(p), p, out=p)
        return indices, np.power(weights, beta, out=weights).astype(np.float32)

    def _strata(self, batch_size: int) -> np.ndarray:
        """0, 1, ..., batch_size - 1 as floats (kept for the last batch size asked)."""
        if len(self._starts) != batch_size:
            self._starts = np.arange(batch_size, dtype=np.float64)
        return self._starts

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Set p = priorities + eps for sampled slots (priorities finite and >= 0).

        Args:
            indices: Slots already added.
            priorities: Finite priorities >= 0, same shape (e.g. |TD error|).

        Raises:
            ValueError: If the shapes differ, an index was never added, or a priority is negative,
                NaN or infinite.
        """
        indices = np.asarray(indices, dtype=np.int64)
        priorities = np.asarray(priorities, dtype=np.float64)
        if indices.shape != priorities.shape:
            raise ValueError(f"priorities: shape {priorities.shape} != indices {indices.shape}")
        if indices.ndim != 1:
            indices, priorities = indices.reshape(-1), priorities.reshape(-1)
        if len(indices) == 0:
            return
        # As unsigned, a negative index is huge: one reduction checks both ends.
        if np.maximum.reduce(indices.view(np.uint64)) >= self._seen:
            raise ValueError(f"indices must be slots already added, in [0, {self._seen})")
        if not np.minimum.reduce(priorities) >= 0.0:  # NaN fails too
            raise ValueError("priorities must be finite and >= 0 (got NaN or negative)")
        values = np.add(priorities, self.eps)
        np.power(values, self.alpha, out=values)
        top = float(np.maximum.reduce(values))  # inf where a priority is inf, unless alpha = 0
        if not math.isfinite(top) or (self.alpha == 0.0 and np.isinf(priorities).any()):
            raise ValueError("priorities must be finite and >= 0 (got inf)")
        self._tree.assign(indices, values, top)

    def priorities(self, indices: np.ndarray) -> np.ndarray:
        """Stored p^alpha at `indices`.

        Args:
            indices: The slots.

        Returns:
            float64 p^alpha per slot.
        """
        return self._tree.get(indices)

    def state_dict(self) -> dict[str, Any]:
        """Tree leaves, max priority, slot count and generator state."""
        return {
            "tree": self._tree.state_dict(),
            "seen": self._seen,
            "rng": self._rng.bit_generator.state,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what `state_dict` returned.

        Args:
            state: What ``state_dict()`` returned.
        """
        leaves = len(state["tree"]["leaves"])
        self._tree = self._tree_class(leaves)
        self._tree.load_state_dict(state["tree"])
        self._seen = int(state["seen"])
        self._rng.bit_generator.state = state["rng"]
