"""The storages of a partitioned memory's parts: one shared array block, or one each."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dqnlib.replay.buffer import ReplayBuffer
from dqnlib.replay.partition import Partition
from dqnlib.replay.storage import ArrayStorage, Storage


def compose_storages(
    main: ReplayBuffer, partitions: Sequence[Partition]
) -> tuple[dict[str, np.ndarray] | None, list[Storage]]:
    """The storage of every part (main first), and their shared array block if they have one.

    ``main`` is only read: with an ``ArrayStorage`` in main and no partition storage, a new
    block holds every part (main's storage stays unused); otherwise main's storage is main's
    part and a partition without storage gets an ``ArrayStorage`` like main's.

    Args:
        main: The partitioned memory's main buffer.
        partitions: Its partitions, in order.

    Returns:
        The block (None without one) and the storages, main's first.

    Raises:
        TypeError: If a partition has no storage and main's is not an ``ArrayStorage``.
        ValueError: If a partition's storage is not empty or is used by another part.
    """
    settings = {
        "observation_shape": main.observation_shape,
        "observation_dtype": main.observation_dtype,
        "action_shape": main.action_shape,
        "action_dtype": main.action_dtype,
    }
    first = main.storage
    if isinstance(first, ArrayStorage) and all(p.storage is None for p in partitions):
        block, storages = ArrayStorage.split(
            [main.capacity] + [p.capacity for p in partitions], **settings
        )
        return block, list(storages)
    storages: list[Storage] = [first]
    for p in partitions:
        storage = p.storage
        if storage is None:
            if not isinstance(first, ArrayStorage):
                raise TypeError(
                    f"partition {p.name!r}: give it a storage (main's storage is a "
                    f"{type(first).__name__}, not an ArrayStorage to copy)"
                )
            storage = ArrayStorage(p.capacity, **settings)
        elif len(storage) != 0:
            raise ValueError(f"partition {p.name!r}: storage must be empty")
        elif any(storage is s for s in storages):
            raise ValueError(f"partition {p.name!r}: storage is already used by another part")
        storages.append(storage)
    return None, storages
