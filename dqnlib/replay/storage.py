"""Where transitions live: the `Storage` protocol and `ArrayStorage`, circular numpy arrays."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

#: Fields every storage returns from `get`.
BATCH_FIELDS = ("obs", "action", "reward", "discount", "next_obs")


@runtime_checkable
class Storage(Protocol):
    """Slot-addressed transition store.

    Contract (what samplers and buffers rely on):

    - `add(transitions)` receives the dict the n-step accumulator emits: arrays with a common
      leading length, keys obs, action, reward, discount, next_obs, terminated, env_id and
      episode_start (bool: obs is the first of its episode), plus optional key/flag entries,
      emitted in time order per env. It returns the int64 slot of each transition it stored
      (a storage may store fewer than it was given, e.g. only the last `capacity`).
    - Slots are filled 0, 1, 2, ... and then reused circularly, so every slot `< len(storage)`
      holds a transition and may be sampled; a sampler learns about (re)written slots from the
      indices `add` returns.
    - `get(indices)` returns a dict with at least obs, action, reward, discount, next_obs as
      arrays with leading dim `len(indices)`; how next_obs is kept (array, frame references) is
      the storage's business.
    - `state_dict()` / `load_state_dict()` round-trip the contents (plain data and arrays only).
    """

    capacity: int

    def __len__(self) -> int: ...

    def add(self, transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        """Store transitions and return the slot of each one stored.

        Args:
            transitions: The n-step accumulator's dict of arrays (see the class).

        Returns:
            int64 slots.
        """
        ...

    def get(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The batch fields at slots.

        Args:
            indices: Slots ``< len(storage)``.

        Returns:
            At least obs, action, reward, discount and next_obs, each with leading dim
                ``len(indices)``.
        """
        ...

    def state_dict(self) -> dict[str, Any]:
        """The contents as plain data and arrays."""
        ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` returned.

        Args:
            state: What ``state_dict()`` returned.
        """
        ...


@runtime_checkable
class SingleAddStorage(Storage, Protocol):
    """A `Storage` that can also write one transition without building a dict of arrays.

    `add_one(obs, action, reward, discount, next_obs)` stores one transition (obs and next_obs
    of the observation shape, action of the action shape or a scalar, reward and discount
    floats, already summed over its n steps) at the next slot, exactly as `add` would store it,
    and returns that slot. `ReplayBuffer` uses it for plain single-env adds when the storage
    has it; storages without it get the general `add`.
    """

    def add_one(
        self,
        obs: np.ndarray,
        action: np.ndarray | int,
        reward: float,
        discount: float,
        next_obs: np.ndarray,
    ) -> int:
        """Store one transition at the next slot.

        Args:
            obs: The observation, of the observation shape.
            action: The action, of the action shape (or a scalar).
            reward: The reward summed over its n steps.
            discount: gamma^m * (1 - terminated).
            next_obs: The observation m steps later.

        Returns:
            The slot written.
        """
        ...


def allocate_arrays(
    capacity: int,
    observation_shape: Sequence[int],
    observation_dtype: np.typing.DTypeLike,
    action_shape: Sequence[int],
    action_dtype: np.typing.DTypeLike,
) -> dict[str, np.ndarray]:
    """Zeroed arrays for `capacity` transitions (np.zeros: pages cost memory once written).

    Args:
        capacity: Transitions to hold.
        observation_shape: The shape of one observation.
        observation_dtype: The observations' dtype.
        action_shape: The shape of one action (``()`` for a Discrete one).
        action_dtype: The actions' dtype.

    Returns:
        Arrays by field (obs, action, reward, discount, next_obs), reward and discount float32.
    """
    obs_shape = (capacity, *observation_shape)
    return {
        "obs": np.zeros(obs_shape, dtype=observation_dtype),
        "action": np.zeros((capacity, *action_shape), dtype=action_dtype),
        "reward": np.zeros(capacity, dtype=np.float32),
        "discount": np.zeros(capacity, dtype=np.float32),
        "next_obs": np.zeros(obs_shape, dtype=observation_dtype),
    }


def gather(arrays: Mapping[str, np.ndarray], indices: np.ndarray) -> dict[str, np.ndarray]:
    """`{field: array[indices]}` for the batch fields (np.take: the fast gather).

    Args:
        arrays: Arrays by field, with at least the batch fields.
        indices: Rows to take.

    Returns:
        Copies of the rows, by batch field.
    """
    return {name: arrays[name].take(indices, axis=0) for name in BATCH_FIELDS}


class ArrayStorage:
    """Preallocated circular arrays for obs, action, reward, discount and next_obs.

    Dtypes are kept (uint8 observations stay uint8); reward and discount are float32.
    `arrays` lets several storages share one block (see `ArrayStorage.split`).

    Args:
        capacity: Transitions held (an int > 0).
        observation_shape: The shape of one observation.
        observation_dtype: The observations' dtype (kept).
        action_shape: The shape of one action; default ``()`` (a Discrete action).
        action_dtype: The actions' dtype; default int64.
        arrays: Arrays of ``capacity`` rows to write into (views of a shared block); None: allocate
            them.

    Raises:
        TypeError: If ``capacity`` is not an int.
        ValueError: If ``capacity`` <= 0 or an array of ``arrays`` is not ``capacity`` long.
    """

    def __init__(
        self,
        capacity: int,
        observation_shape: Sequence[int],
        observation_dtype: np.typing.DTypeLike,
        *,
        action_shape: Sequence[int] = (),
        action_dtype: np.typing.DTypeLike = np.int64,
        arrays: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer)):
            raise TypeError(f"capacity must be an int, got {capacity!r}")
        if capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {capacity}")
        self.capacity = int(capacity)
        self.observation_shape = tuple(int(d) for d in observation_shape)
        self.observation_dtype = np.dtype(observation_dtype)
        self.action_shape = tuple(int(d) for d in action_shape)
        self.action_dtype = np.dtype(action_dtype)
        if arrays is None:
            arrays = allocate_arrays(
                self.capacity,
                self.observation_shape,
                self.observation_dtype,
                self.action_shape,
                self.action_dtype,
            )
        elif any(len(arrays[name]) != self.capacity for name in BATCH_FIELDS):
            raise ValueError("arrays must all have length capacity")
        self._arrays = dict(arrays)
        # The same arrays by field, for add_one (load_state_dict writes in place: they stay).
        self._obs, self._action, self._reward, self._discount, self._next_obs = (
            self._arrays[name] for name in BATCH_FIELDS
        )
        self._cursor = 0
        self._size = 0

    @classmethod
    def split(
        cls,
        capacities: Sequence[int],
        observation_shape: Sequence[int],
        observation_dtype: np.typing.DTypeLike,
        *,
        action_shape: Sequence[int] = (),
        action_dtype: np.typing.DTypeLike = np.int64,
    ) -> tuple[dict[str, np.ndarray], list[ArrayStorage]]:
        """One block of arrays and one storage per capacity, each a view of its own range.

        Storage i writes local slots into block rows `sum(capacities[:i]) + slot`, so one
        `gather(block, global_indices)` reads a batch drawn from several storages.

        Args:
            capacities: Each storage's capacity (ints > 0; at least one).
            observation_shape: The shape of one observation.
            observation_dtype: The observations' dtype.
            action_shape: The shape of one action; default ``()``.
            action_dtype: The actions' dtype; default int64.

        Returns:
            The block (arrays by field, ``sum(capacities)`` rows) and the storages, in order.

        Raises:
            ValueError: If ``capacities`` is empty or holds a value <= 0.
        """
        if not capacities or any(c <= 0 for c in capacities):
            raise ValueError(f"capacities must be a non-empty list of ints > 0, got {capacities}")
        block = allocate_arrays(
            int(sum(capacities)), observation_shape, observation_dtype, action_shape, action_dtype
        )
        storages, start = [], 0
        for capacity in capacities:
            views = {name: a[start : start + capacity] for name, a in block.items()}
            storages.append(
                cls(
                    capacity,
                    observation_shape,
                    observation_dtype,
                    action_shape=action_shape,
                    action_dtype=action_dtype,
                    arrays=views,
                )
            )
            start += capacity
        return block, storages

    def __len__(self) -> int:
        return self._size

    def add(self, transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        """Write transitions at the cursor (wrapping around); return their slots.

        When given more than `capacity` transitions, only the last `capacity` are stored.

        Args:
            transitions: Arrays by field with one common length (the batch fields are read).

        Returns:
            int64 slots of the transitions stored.

        Raises:
            ValueError: If the batch fields differ in length.
        """
        t, count = transitions, len(transitions["obs"])
        if not (
            len(t["action"])
            == len(t["reward"])
            == len(t["discount"])
            == len(t["next_obs"])
            == count
        ):
            raise ValueError(f"transitions: all of {BATCH_FIELDS} need the same length")
        skip = max(count - self.capacity, 0)
        stored, start = count - skip, self._cursor
        if start + stored <= self.capacity:  # no wrap: slice writes, the cheap case
            slots = np.arange(start, start + stored)
            rows: slice | np.ndarray = slice(start, start + stored)
        else:
            slots = rows = (start + np.arange(stored)) % self.capacity
        arrays = self._arrays
        for name in BATCH_FIELDS:
            arrays[name][rows] = transitions[name][skip:] if skip else transitions[name]
        self._cursor = (start + stored) % self.capacity
        self._size = min(self._size + stored, self.capacity)
        return slots

    def add_one(
        self,
        obs: np.ndarray,
        action: np.ndarray | int,
        reward: float,
        discount: float,
        next_obs: np.ndarray,
    ) -> int:
        """Write one transition at the cursor (see `SingleAddStorage`); return its slot.

        Args:
            obs: The observation.
            action: The action (an array of the action shape, or a scalar).
            reward: The reward summed over its n steps.
            discount: gamma^m * (1 - terminated).
            next_obs: The observation m steps later.

        Returns:
            The slot written.
        """
        slot = self._cursor
        self._obs[slot] = obs
        self._action[slot] = action
        self._reward[slot] = reward
        self._discount[slot] = discount
        self._next_obs[slot] = next_obs
        self._cursor = slot + 1 if slot + 1 < self.capacity else 0
        if self._size < self.capacity:
            self._size += 1
        return slot

    def get(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The batch fields at `indices` (copies).

        Args:
            indices: Slots ``< len(storage)``.

        Returns:
            The batch fields, by name.
        """
        return gather(self._arrays, indices)

    def state_dict(self) -> dict[str, Any]:
        """Cursor, size and copies of the filled rows."""
        state: dict[str, Any] = {"cursor": self._cursor, "size": self._size}
        for name in BATCH_FIELDS:
            state[name] = self._arrays[name][: self._size].copy()
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore in place (shared blocks stay shared).

        Args:
            state: What ``state_dict()`` returned.

        Raises:
            ValueError: If the saved size or a field's shape does not fit this storage.
        """
        size = int(state["size"])
        if not 0 <= size <= self.capacity:
            raise ValueError(f"state: size {size} does not fit capacity {self.capacity}")
        for name in BATCH_FIELDS:
            saved = np.asarray(state[name])
            if saved.shape[1:] != self._arrays[name].shape[1:] or len(saved) != size:
                raise ValueError(f"state: field {name!r} has shape {saved.shape}")
            self._arrays[name][:size] = saved
        self._cursor = int(state["cursor"])
        self._size = size
