"""`PartitionRouter`: which part of a partitioned memory each transition goes to."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.partition import Partition


class PartitionRouter:
    """Routes transitions to parts: 0 for main, i for the first partition (in order) whose
    route or key takes it. ``PartitionedReplay`` routes what it stores with one; an Ape-X
    actor routes with its own where the transitions are made, so a shard stores them as
    routed.

    Args:
        partitions: At least one ``Partition``, unique names and keys.
        main_key: The per-env key of main (differs from every partition key).

    Raises:
        TypeError: If ``partitions`` is empty or holds other objects.
        ValueError: If names or keys repeat, or a key equals ``main_key``.
    """

    def __init__(self, partitions: Sequence[Partition], main_key: str | int = "main") -> None:
        partitions = list(partitions)
        if not partitions or not all(isinstance(p, Partition) for p in partitions):
            raise TypeError("partitions must be a non-empty sequence of Partition")
        names = [p.name for p in partitions]
        if len(set(names)) != len(names):
            raise ValueError(f"partitions: names must be unique, got {names}")
        keys = [p.key for p in partitions if p.key is not None]
        if len(set(keys)) != len(keys) or main_key in keys:
            raise ValueError(f"partitions: keys must be unique and differ from main_key, {keys}")
        self.partitions, self.main_key = partitions, main_key
        self._known_keys = np.array([main_key, *keys])

    def check_keys(self, keys: Any) -> None:
        """Refuse keys that are neither ``main_key`` nor a partition's.

        Args:
            keys: Per-transition (or per-env) keys.

        Raises:
            ValueError: If a key is unknown (the message lists the known ones).
        """
        unknown = ~np.isin(np.asarray(keys), self._known_keys)
        if unknown.any():
            raise ValueError(
                f"key: unknown partition keys {np.unique(np.asarray(keys)[unknown]).tolist()},"
                f" known: {self._known_keys.tolist()}"
            )

    def route(self, transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        """Each transition's part (0 = main, i = the i-th partition).

        Args:
            transitions: Arrays by name with one common leading length (``key`` optional).

        Returns:
            int64 parts ``[t]``.

        Raises:
            ValueError: If a key is unknown or a route returns the wrong shape.
        """
        keys = transitions.get("key")
        if keys is not None:
            self.check_keys(keys)
        count = len(transitions["obs"])
        hits = []
        for p in self.partitions:  # every route sees the transitions, in partition order
            hit = None
            if p.route is not None:
                hit = np.asarray(p.route(transitions), dtype=bool)
                if hit.shape != (count,):
                    raise ValueError(
                        f"route of {p.name!r} returned shape {hit.shape}, not ({count},)"
                    )
            if p.key is not None and keys is not None:
                hit = keys == p.key if hit is None else hit | (keys == p.key)
            hits.append(hit)
        part = np.zeros(count, dtype=np.int64)
        for g in range(len(hits), 0, -1):  # written last to first: the first match wins
            if hits[g - 1] is not None:
                part[hits[g - 1]] = g
        return part
