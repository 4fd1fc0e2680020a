"""The partitioned memory over sequences: a sequence goes to the first partition whose route
holds for one of its trained steps (one that contains a failure, say), and every batch takes
each partition's share of sequences, the rest from the main memory."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.batch import Batch, check_batch_size
from dqnlib.replay.partition import Partition
from dqnlib.replay.samplers import Sampler, UniformSampler
from dqnlib.replay.sequence_replay import SequenceReplay, SequenceStorage


def _counts(wanted: list[int], sizes: list[int], batch_size: int) -> list[int]:
    """Sequences drawn from each part: each partition its share (at most what it holds),
    main the rest; an empty main's rest split over the partitions by what they hold."""
    counts = [0] + [min(w, s) for w, s in zip(wanted[1:], sizes[1:], strict=True)]
    rest = batch_size - sum(counts)
    if sizes[0]:
        counts[0] = rest
        return counts
    held = np.array(sizes[1:], dtype=np.float64)
    extra = np.floor(rest * held / held.sum()).astype(np.int64)
    extra[np.argmax(held)] += rest - int(extra.sum())  # what rounding left to the largest
    return [0, *(c + int(e) for c, e in zip(counts[1:], extra, strict=True))]


class PartitionedSequenceReplay:
    """``main``'s cutter and storage plus one storage and sampler per partition.

    Partitions route by ``route`` only (a predicate over steps, e.g. ``route_terminated``),
    applied to each sequence's trained steps; their ``capacity`` counts sequences. Batch
    ``indices`` are global (part offset + slot, offsets the running sum of the capacities),
    ``partition`` each row's part (0 = main); importance weights are each part's own.

    Args:
        main: An empty ``SequenceReplay``: its cutter, storage and sampler are main's.
        partitions: Partitions with a ``route`` (no ``key``), unique names.
        seed: Seeds the uniform samplers of partitions without one (partition i: seed + i).

    Raises:
        ValueError: If ``main`` is not empty, a partition routes by key or names repeat.
    """

    def __init__(
        self, main: SequenceReplay, partitions: Sequence[Partition], seed: int | None = None
    ) -> None:
        if len(main):
            raise ValueError("main must be empty when partitioned")
        names = [p.name for p in partitions]
        if not partitions or len(set(names)) != len(names):
            raise ValueError(f"partitions: give at least one, uniquely named, got {names}")
        for p in partitions:
            if p.route is None or p.key is not None:
                raise ValueError(
                    f"partition {p.name!r}: sequences are routed by a route over their steps, "
                    "not by a per-env key"
                )
        self.main, self.partitions, self.cutter = main, list(partitions), main.cutter
        base = main.storage
        self.storages = [base] + [
            SequenceStorage(
                p.capacity, main.layout, base.observation_shape, base.observation_dtype,
                base.action_shape, base.action_dtype,
            )
            for p in partitions
        ]  # fmt: skip
        self.samplers: list[Sampler] = [main.sampler] + [
            UniformSampler(None if seed is None else seed + i) if p.sampler is None else p.sampler
            for i, p in enumerate(partitions, start=1)
        ]
        self.offsets = np.cumsum([0] + [s.capacity for s in self.storages[:-1]])

    def __len__(self) -> int:
        return sum(len(s) for s in self.storages)

    @property
    def uses_priorities(self) -> bool:
        """Whether any part's sampler uses priorities."""
        return any(s.uses_priorities for s in self.samplers)

    def fill_levels(self) -> dict[str, int]:
        """Sequences held, by part (``main`` first)."""
        names = ["main", *(p.name for p in self.partitions)]
        return {name: len(s) for name, s in zip(names, self.storages, strict=True)}

    def _part(self, sequence: dict[str, Any]) -> int:
        trained = {name: marks[sequence["burn"] :] for name, marks in sequence["flags"].items()}
        for i, partition in enumerate(self.partitions, start=1):
            if np.asarray(partition.route(trained), dtype=bool).any():
                return i
        return 0

    def extend(
        self, transitions: Mapping[str, np.ndarray], parts: np.ndarray | None = None
    ) -> np.ndarray:
        """Take one-step transitions; store each sequence they complete in its part.

        Args:
            transitions: Arrays by name with one common leading length, ``state`` among them.
            parts: Must be None: sequences are routed here, when they are complete.

        Returns:
            int64 global slots of the sequences completed, in order.

        Raises:
            ValueError: If ``parts`` is given.
        """
        if parts is not None:
            raise ValueError("parts: sequences are routed when complete, here, not when made")
        slots = []
        for sequence in self.cutter.add(transitions):
            part = self._part(sequence)
            slot = self.storages[part].add([sequence])
            self.samplers[part].on_add(slot)
            slots.append(int(self.offsets[part] + slot[0]))
        return np.array(slots, dtype=np.int64)

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """Draw ``batch_size`` sequences: each partition's share, the rest from main.

        Args:
            batch_size: Sequences to draw (an int > 0).
            step: The env step, for annealed samplers.

        Returns:
            The batch (``partition`` set).

        Raises:
            ValueError: If no part holds a sequence.
        """
        check_batch_size(batch_size)
        sizes = [len(s) for s in self.storages]
        if not any(sizes):
            raise ValueError("cannot sample from a sequence replay that holds no sequence yet")
        wanted = [0, *(p.count(batch_size) for p in self.partitions)]
        pieces, weights, indices, owners = [], [], [], []
        for part, count in enumerate(_counts(wanted, sizes, batch_size)):
            if count == 0:
                continue
            local, w = self.samplers[part].sample(sizes[part], count, step)
            pieces.append(self.storages[part].get(local))
            weights.append(w)
            indices.append(self.offsets[part] + local)
            owners.append(np.full(count, part))
        data = {name: np.concatenate([p[name] for p in pieces]) for name in pieces[0]}
        obs = data["obs"]
        return Batch(
            obs, data["action"], data["reward"], data["discount"], obs,
            np.concatenate(weights).astype(np.float32), np.concatenate(indices),
            np.concatenate(owners), mask=data["mask"], state=data["state"],
            extras={"bootstrap": data["bootstrap"]},
        )  # fmt: skip

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Give sampled sequences new priorities, each in its part.

        Args:
            indices: The batch's global ``indices``.
            td_errors: Per-sequence priorities, same shape.

        Raises:
            ValueError: If the shapes differ.
        """
        indices, td_errors = np.asarray(indices, dtype=np.int64), np.asarray(td_errors)
        if indices.shape != td_errors.shape:
            raise ValueError(f"td_errors: shape {td_errors.shape} != indices {indices.shape}")
        part = np.searchsorted(self.offsets, indices, side="right") - 1
        for p in np.unique(part):
            rows = part == p
            local = indices[rows] - self.offsets[p]
            self.samplers[p].update_priorities(local, np.abs(td_errors[rows], dtype=np.float64))

    def state_dict(self) -> dict[str, Any]:
        """Every part's storage and sampler, and the cutter's pending steps."""
        return {
            "storages": [s.state_dict() for s in self.storages],
            "samplers": [s.state_dict() for s in self.samplers],
            "cutter": self.cutter.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()`` into a replay built with the same arguments.

        Args:
            state: What ``state_dict()`` returned.
        """
        for storage, saved in zip(self.storages, state["storages"], strict=True):
            storage.load_state_dict(saved)
        for sampler, saved in zip(self.samplers, state["samplers"], strict=True):
            sampler.load_state_dict(saved)
        self.cutter.load_state_dict(state["cutter"])
