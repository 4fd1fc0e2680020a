"""The thesis' partitioned memory: small memories for rare, interesting transitions.

Each batch holds a fixed share from every partition and the rest from the main memory, so rare
transitions (e.g. failures) are trained on every step without prioritisation's cost.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dqnlib.replay.batch import Batch, check_batch_size
from dqnlib.replay.buffer import ReplayBuffer
from dqnlib.replay.inlet import deprecated_add, legacy_windows, restore_legacy_windows
from dqnlib.replay.partition import Partition
from dqnlib.replay.partition_storage import compose_storages
from dqnlib.replay.routing import PartitionRouter
from dqnlib.replay.samplers import UniformSampler
from dqnlib.replay.storage import BATCH_FIELDS, gather


@dataclass(frozen=True)
class _Plan:
    """How a batch of one size is drawn; valid while no part's count in it changes."""

    parts: np.ndarray  # per uniform item: its part (its bound is that part's current size)
    offsets: np.ndarray  # per uniform item: block row of its part's slot 0
    others: tuple[tuple[int, int], ...]  # (part, count) drawn by the part's own sampler
    segments: tuple[tuple[int, int], ...]  # (part, count) in batch order, counts > 0
    partition: np.ndarray  # per batch row: its part (copied into every Batch)


class PartitionedReplay:
    """Main memory plus partitions, with the `ReplayBuffer` extend/sample API.

    `main` (an empty `ReplayBuffer`) is only read, none of its attributes is reassigned: it
    gives main's settings (capacity, observation and action shape and dtype) and main's
    sampler, which this memory drives (adds, draws, priorities, state). Store through this
    memory, not through main. It composes its own parts:

    - Routing: `extend` stores completed n-step transitions (a `Collector` or an
      `NStepInlet` hands them out) in the part its `PartitionRouter` names, or in the parts
      given with them (routed where they were made, by an Ape-X actor).
    - Storages, main's first. When main's storage is an `ArrayStorage` and no partition
      brings one, every part is a view of one new array block of `main.capacity + sum of
      the partition capacities` rows (one gather per field per batch); main's storage stays
      unused and empty (`len(main) == 0`). Its zeroed arrays are never written, so they take
      address space but no resident memory (np.zeros pages are committed when first
      written): the memory used is the block's written rows. Otherwise every part has its
      own storage: main's storage object (which then holds main's part) and each
      `Partition.storage` (e.g. `FrameStorage`s for stacked frames), or a new `ArrayStorage`
      like main's for a partition without one; a batch then costs one `get` per part.
    - Samplers: main's and each partition's. Those that declare `uniform` (and partitions
      without one) are drawn together in one vectorised draw, from main's sampler when it is
      a `UniformSampler`, else from a generator seeded by `seed`.

    Each batch holds `share` items from each partition and the rest from main; a partition
    holding fewer than its share gives what it has and main makes up the shortfall. While
    main is still empty, its part of the batch is drawn from the partitions that hold data,
    split in proportion to how many transitions each holds (largest remainders, ties to the
    earlier partition), as if drawn uniformly from their union; only a memory that is empty
    everywhere cannot be sampled. `Batch.partition` gives each row's part (0 = main, i = the
    i-th partition); Batch.indices are global rows (part offset + local slot, offsets the
    running sum of the capacities), so `update_priorities` reaches the right part. Per-env
    keys must be `main_key` or a partition key. Importance weights are each part's own (ones
    for uniform parts).

    Args:
        main: An empty ``ReplayBuffer``: main's settings, sampler and storage.
        partitions: At least one ``Partition``, unique names and keys.
        main_key: The per-env key of main (differs from every partition key).
        seed: Seeds the shared uniform draw when main's sampler is not a ``UniformSampler``.

    Raises:
        TypeError: If ``main`` is not a ``ReplayBuffer`` or ``partitions`` holds other objects, or a
            partition without storage meets a main storage that is not an ``ArrayStorage``.
        ValueError: If ``main`` is not empty, names or keys repeat, fractional shares sum over 1, or
            a partition's storage is not empty or shared.
    """

    def __init__(
        self,
        main: ReplayBuffer,
        partitions: Sequence[Partition],
        *,
        main_key: str | int = "main",
        seed: int | np.random.Generator | None = None,
    ) -> None:
        if not isinstance(main, ReplayBuffer):
            raise TypeError(f"main must be a ReplayBuffer, got {type(main).__name__}")
        if len(main) != 0:
            raise ValueError("main must be empty when partitioned")
        router = PartitionRouter(partitions, main_key)
        partitions = router.partitions
        fraction = sum(p.share for p in partitions if isinstance(p.share, float))
        if fraction > 1.0:
            raise ValueError(f"share: fractional shares sum to {fraction} > 1")
        self.main, self.partitions, self.router = main, partitions, router
        self.legacy_settings = main.legacy_settings
        # What a step must be shaped as (an `NStepInlet` reads them): main's.
        self.observation_shape, self.observation_dtype = (
            main.observation_shape,
            main.observation_dtype,
        )
        self.action_shape, self.action_dtype = main.action_shape, main.action_dtype
        self._block, storages = compose_storages(main, partitions)
        self._storages = storages
        self._offsets = np.cumsum([0] + [s.capacity for s in storages[:-1]])
        self._ends = self._offsets + [s.capacity for s in storages]
        main_uniform = main.sampler.uniform and isinstance(main.sampler, UniformSampler)
        self._uniform = main.sampler if main_uniform else UniformSampler(seed)
        self._own_uniform = not main_uniform
        # samplers[g] is None where part g is drawn by the shared uniform sampler (samplers
        # that declare `uniform`, and partitions without a sampler).
        self._samplers = [None if main.sampler.uniform else main.sampler] + [
            None if p.sampler is None or p.sampler.uniform else p.sampler for p in partitions
        ]
        self._sizes = (0,) * len(storages)
        self._size_array = np.zeros(len(storages), dtype=np.int64)  # the bounds of uniform draws
        self._plans: dict[int, _Plan] = {}
        # The most items any cached plan asks of each partition: a plan stays valid while
        # every partition holds at least that many (its counts are then min(wanted, size)).
        self._asked = [0] * len(partitions)

    def __len__(self) -> int:
        return sum(self._sizes)

    @property
    def uses_priorities(self) -> bool:
        """Whether ``update_priorities`` changes anything: False when every part samples
        uniformly, so a learner may skip computing priorities."""
        return any(sampler is not None for sampler in self._samplers)

    def fill_levels(self) -> dict[str, int]:
        """Transitions held by main and by each partition."""
        return {"main": self._sizes[0]} | {
            p.name: n for p, n in zip(self.partitions, self._sizes[1:], strict=True)
        }

    def check_keys(self, keys: Any) -> None:
        """Refuse keys that are neither ``main_key`` nor a partition's (``NStepInlet`` asks
        before it accumulates a step).

        Args:
            keys: Per-env or per-transition keys.

        Raises:
            ValueError: If a key is unknown.
        """
        self.router.check_keys(keys)

    def extend(
        self, transitions: Mapping[str, np.ndarray], parts: np.ndarray | None = None
    ) -> np.ndarray:
        """Store completed (n-step) transitions in their parts (``parts`` as a
        ``PartitionRouter`` gives them, else routed here); each part's sampler hears of its
        slots.

        Args:
            transitions: Arrays by name with one common leading length.
            parts: Each transition's part; None: routed here.

        Returns:
            int64 global rows, in input order, for ``update_priorities``.

        Raises:
            ValueError: If a key is unknown, a route returns the wrong shape, or ``parts`` has
                the wrong shape or a part out of range.
        """
        part = self.router.route(transitions) if parts is None else np.asarray(parts, np.int64)
        count = len(transitions["obs"])
        if part.shape != (count,):
            raise ValueError(f"parts: shape {part.shape}, expected ({count},)")
        if count and (part.min() < 0 or part.max() >= len(self._storages)):
            raise ValueError(f"parts must be in [0, {len(self._storages)}), got {part}")
        rows = np.empty(count, dtype=np.int64)
        if count == 1:  # one transition (a single-env step): no masks to take
            rows[:] = self._store(int(part[0]), transitions)
        else:
            for g, n in enumerate(np.bincount(part, minlength=len(self._storages)).tolist()):
                if n == count > 0:
                    rows[:] = self._store(g, transitions)
                elif n:
                    mask = part == g
                    rows[mask] = self._store(g, {k: v[mask] for k, v in transitions.items()})
        sizes = tuple(len(s) for s in self._storages)
        if sizes != self._sizes:
            self._set_sizes(sizes)
        return rows

    add = deprecated_add  # 0.2's raw-step door, onto an NStepInlet

    def _store(self, g: int, transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        """Write to part ``g``; its sampler hears of the slots; returns their global rows."""
        slots = self._storages[g].add(transitions)
        sampler = self._samplers[g]
        if sampler is not None:
            sampler.on_add(slots)
        return slots + self._offsets[g]

    def _set_sizes(self, sizes: tuple[int, ...]) -> None:
        """New fill levels; drop the cached plans only where a part's count in them changes
        (while main was empty, every count depends on every fill level)."""
        old, self._sizes = self._sizes, sizes
        self._size_array[:] = sizes
        if old[0] == 0 or any(n < a for n, a in zip(old[1:], self._asked, strict=True)):
            self._plans = {}
            self._asked = [0] * len(self.partitions)

    def _plan(self, batch_size: int) -> _Plan:
        check_batch_size(batch_size)
        wanted = [p.count(batch_size) for p in self.partitions]
        if sum(wanted) > batch_size:
            raise ValueError(f"share: partitions want {sum(wanted)} > batch_size {batch_size}")
        if sum(self._sizes) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        self._asked = [max(a, w) for a, w in zip(self._asked, wanted, strict=True)]
        counts = [min(w, n) for w, n in zip(wanted, self._sizes[1:], strict=True)]
        counts.insert(0, batch_size - sum(counts))
        if self._sizes[0] == 0:  # main's items come from the partitions that hold data
            extra = _apportion(counts[0], self._sizes[1:])
            counts = [0] + [c + e for c, e in zip(counts[1:], extra, strict=True)]
        uniform = [g for g, s in enumerate(self._samplers) if s is None]
        others = tuple(
            (g, counts[g]) for g, s in enumerate(self._samplers) if s is not None and counts[g]
        )
        segments = tuple((g, counts[g]) for g in uniform if counts[g]) + others
        return _Plan(
            parts=np.repeat(np.array(uniform, dtype=np.int64), [counts[g] for g in uniform]),
            offsets=np.repeat(self._offsets[uniform], [counts[g] for g in uniform]),
            others=others,
            segments=segments,
            partition=np.repeat([g for g, _ in segments], [c for _, c in segments]).astype(
                np.int64
            ),
        )

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """A batch with every partition's share (see the class docstring for shortfalls).

        Args:
            batch_size: Rows to draw (an int > 0, at least the partitions' shares).
            step: The env step, for annealed samplers.

        Returns:
            The batch, with ``partition`` set.

        Raises:
            ValueError: If the shares exceed ``batch_size`` or the memory is empty.
        """
        plan = self._plans.get(batch_size)
        if plan is None:
            plan = self._plans[batch_size] = self._plan(batch_size)
        bounds = self._size_array.take(plan.parts)
        indices = self._uniform.draw(bounds, len(bounds)) + plan.offsets
        weights = np.ones(len(indices), dtype=np.float32)
        if plan.others:
            parts, part_weights = [indices], [weights]
            for g, count in plan.others:
                local, w = self._samplers[g].sample(self._sizes[g], count, step)
                parts.append(local + self._offsets[g])
                part_weights.append(w)
            indices, weights = np.concatenate(parts), np.concatenate(part_weights)
        if self._block is None:
            data = self._get(indices, plan.segments)
        else:
            data = gather(self._block, indices)  # one gather per field, every part at once
        return Batch(
            data["obs"],
            data["action"],
            data["reward"],
            data["discount"],
            data["next_obs"],
            weights,
            indices,
            plan.partition.copy(),  # a copy: a caller may change a batch
        )

    def _get(self, indices: np.ndarray, segments: tuple[tuple[int, int], ...]) -> dict:
        """Batch fields from each part's own storage; `segments` say which rows are whose."""
        pieces, start = [], 0
        for g, count in segments:
            local = indices[start : start + count] - self._offsets[g]
            pieces.append(self._storages[g].get(local))
            start += count
        if len(pieces) == 1:
            return pieces[0]
        return {name: np.concatenate([p[name] for p in pieces]) for name in BATCH_FIELDS}

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Send |td_error| to the samplers of the parts the indices belong to.

        Args:
            indices: The batch's global ``indices``.
            td_errors: Per-row errors, same shape.

        Raises:
            ValueError: If the shapes differ or an index is out of range.
        """
        indices = np.asarray(indices, dtype=np.int64)
        td_errors = np.asarray(td_errors, dtype=np.float64)
        if indices.shape != td_errors.shape:
            raise ValueError(f"td_errors: shape {td_errors.shape} != indices {indices.shape}")
        if len(indices) and (indices.min() < 0 or indices.max() >= self._ends[-1]):
            raise ValueError(f"indices must be block rows in [0, {self._ends[-1]})")
        part = np.searchsorted(self._ends, indices, side="right")
        for g, sampler in enumerate(self._samplers):
            mask = part == g
            if sampler is not None and mask.any():
                sampler.update_priorities(indices[mask] - self._offsets[g], np.abs(td_errors[mask]))

    def state_dict(self) -> dict[str, Any]:
        """Main's part (storage, sampler, the input stage's pending n-step windows, under
        "main" in a `ReplayBuffer.state_dict` layout), each partition's storage and sampler,
        the shared uniform sampler when it is this memory's own."""
        return {
            "main": {
                "storage": self._storages[0].state_dict(),
                "sampler": self.main.sampler.state_dict(),
            }
            | legacy_windows(self),
            "partitions": [
                {
                    "storage": storage.state_dict(),
                    "sampler": None if sampler is None else sampler.state_dict(),
                }
                for storage, sampler in zip(self._storages[1:], self._samplers[1:], strict=True)
            ],
            "uniform": self._uniform.state_dict() if self._own_uniform else None,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what `state_dict` returned into one built with the same arguments.

        Args:
            state: What ``state_dict()`` returned.

        Raises:
            ValueError: If it holds another number of partitions.
        """
        if len(state["partitions"]) != len(self.partitions):
            raise ValueError(
                f"state: {len(state['partitions'])} partitions saved, not {len(self.partitions)}"
            )
        main = state["main"]
        self._storages[0].load_state_dict(main["storage"])
        self.main.sampler.load_state_dict(main["sampler"])
        restore_legacy_windows(self, self.legacy_settings, main)
        for storage, sampler, saved in zip(
            self._storages[1:], self._samplers[1:], state["partitions"], strict=True
        ):
            storage.load_state_dict(saved["storage"])
            if sampler is not None:
                sampler.load_state_dict(saved["sampler"])
        if self._own_uniform:
            self._uniform.load_state_dict(state["uniform"])
        self._sizes, self._plans = (0,) * len(self._storages), {}  # forces new plans
        self._set_sizes(tuple(len(s) for s in self._storages))


def _apportion(count: int, sizes: Sequence[int]) -> list[int]:
    """`count` split in proportion to `sizes` (sum > 0): floors, then one more to the largest
    remainders (ties to the earlier part)."""
    total = sum(sizes)
    shares = [count * n // total for n in sizes]
    left = count - sum(shares)
    by_remainder = sorted(range(len(sizes)), key=lambda g: -(count * sizes[g] % total))
    for g in by_remainder[:left]:
        shares[g] += 1
    return shares
