"""`FrameStorage`: stacked-frame transitions that keep each distinct frame once.

A transition's obs and next_obs are stacks of `stack` frames (gymnasium's
`FrameStackObservation`: stack axis first). Consecutive stacks of one env share all frames but
one, and with n-step returns next_obs reappears later as another transition's obs, so storing
stacks as arrays keeps about 2 x stack copies of every frame. Here frames live once in a pool;
a transition holds 2 x stack int32 references into it, and stacks are rebuilt by one gather at
sample time. Frames are matched by content against each env's most recent frames (a 64-bit
fingerprint, then a full comparison), so the storage needs no knowledge of n, of the stack's
padding at reset or of which transitions it is given (a partition that sees only some of them
still gets exact stacks): what `get` returns is byte for byte what `add` was given. A pool
frame is freed when no stored transition refers to it.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.storage import BATCH_FIELDS

_POOL_FIELDS = ("frames", "refcount", "generation")


class FrameStorage:
    """A `Storage` for observations of shape `(stack, *frame_shape)`, frames kept once.

    capacity: transitions held (circular, like `ArrayStorage`). frame_capacity: frames the pool
    starts with (default capacity + capacity // 8 + 64 x stack; long episodes need about one
    frame per transition plus one per episode); the pool grows by half when full (a copy).
    window: how many recent distinct frames of each env are searched for a match; it must
    cover the frames an env writes between a frame's first use and its last reuse (about
    stack + n_step); too small a window costs memory, never exactness. Memory is touched only
    as the pool fills (`np.zeros` pages); `nbytes()` measures it.

    Args:
        capacity: Transitions held (an int > 0).
        observation_shape: ``(stack, *frame_shape)``, at least 2-D with positive sizes.
        observation_dtype: The frames' dtype; default uint8.
        action_shape: The shape of one action; default ``()``.
        action_dtype: The actions' dtype; default int64.
        frame_capacity: Pool frames to start with; None: capacity + capacity // 8 + 64 x stack.
        window: Recent distinct frames of each env searched for a match (an int > 0).

    Raises:
        TypeError: If ``capacity``, ``frame_capacity`` or ``window`` is not an int.
        ValueError: If one of them is <= 0 or ``observation_shape`` is not ``(stack,
            *frame_shape)``.
    """

    def __init__(
        self,
        capacity: int,
        observation_shape: Sequence[int],
        observation_dtype: np.typing.DTypeLike = np.uint8,
        *,
        action_shape: Sequence[int] = (),
        action_dtype: np.typing.DTypeLike = np.int64,
        frame_capacity: int | None = None,
        window: int = 32,
    ) -> None:
        _check_positive_int("capacity", capacity)
        self.observation_shape = tuple(int(d) for d in observation_shape)
        if len(self.observation_shape) < 2 or min(self.observation_shape) < 1:
            raise ValueError(
                "observation_shape must be (stack, *frame_shape) with positive sizes, "
                f"got {self.observation_shape}"
            )
        self.capacity = int(capacity)
        self.stack = self.observation_shape[0]
        self.frame_shape = self.observation_shape[1:]
        self.observation_dtype = np.dtype(observation_dtype)
        self.action_shape = tuple(int(d) for d in action_shape)
        self.action_dtype = np.dtype(action_dtype)
        if frame_capacity is None:
            frame_capacity = self.capacity + self.capacity // 8 + 64 * self.stack
        _check_positive_int("frame_capacity", frame_capacity)
        _check_positive_int("window", window)
        self.window = int(window)
        pool = int(frame_capacity)
        self._frames = np.zeros((pool, *self.frame_shape), dtype=self.observation_dtype)
        self._refcount = np.zeros(pool, dtype=np.int32)
        self._generation = np.zeros(pool, dtype=np.int64)
        self._free = np.zeros(pool, dtype=np.int64)  # stack of freed pool slots
        self._num_free = 0
        self._high_water = 0  # pool slots [0, high_water) have been used
        self._refs = np.zeros((self.capacity, 2, self.stack), dtype=np.int32)  # obs, next_obs
        self._action = np.zeros((self.capacity, *self.action_shape), dtype=self.action_dtype)
        self._reward = np.zeros(self.capacity, dtype=np.float32)
        self._discount = np.zeros(self.capacity, dtype=np.float32)
        self._recent: dict[int, OrderedDict[int, tuple[int, int]]] = {}
        words = -(-self.frame_bytes // 8)
        self._hash_weights = np.random.default_rng(0).integers(  # fixed: not a random part
            1, 2**63, words, dtype=np.uint64
        ) | np.uint64(1)
        self._cursor = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    @property
    def frame_bytes(self) -> int:
        """Bytes of one frame."""
        return int(np.prod(self.frame_shape)) * self.observation_dtype.itemsize

    @property
    def frames_in_use(self) -> int:
        """Distinct frames referred to by the stored transitions."""
        return self._high_water - self._num_free

    def nbytes(self) -> int:
        """Bytes of replay memory touched: used pool slots plus the per-transition arrays."""
        per_frame = self.frame_bytes + 4 + 8 + 8  # frame, refcount, generation, free-list entry
        per_slot = self._refs[0].nbytes + self._action[0].nbytes + 4 + 4
        return self._high_water * per_frame + self.capacity * per_slot

    def add(self, transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        """Store transitions at the cursor (wrapping around); return their slots.

        Reads obs, action, reward, discount, next_obs and env_id (default 0). When given more
        than `capacity` transitions, only the last `capacity` are stored.

        Args:
            transitions: Arrays by field with one common length, obs and next_obs stacks ``[t,
                stack, ...]``.

        Returns:
            int64 slots of the transitions stored.

        Raises:
            ValueError: If the fields differ in length or the stacks do not fit
                ``observation_shape``.
        """
        count = len(transitions["obs"])
        if any(len(transitions[name]) != count for name in BATCH_FIELDS):
            raise ValueError(f"transitions: all of {BATCH_FIELDS} need the same length")
        obs = self._check_stacks("obs", transitions["obs"])
        next_obs = self._check_stacks("next_obs", transitions["next_obs"])
        env_ids = np.asarray(transitions.get("env_id", np.zeros(count, dtype=np.int64)))
        skip = max(count - self.capacity, 0)
        slots = (self._cursor + np.arange(count - skip)) % self.capacity
        if count == 0:
            return slots
        obs, next_obs = obs[skip:], next_obs[skip:]
        prints = np.concatenate([self._fingerprints(obs), self._fingerprints(next_obs)], axis=1)
        for i, (slot, env_id, row) in enumerate(
            zip(slots.tolist(), env_ids[skip:].tolist(), prints.tolist(), strict=True)
        ):
            recent = self._recent.setdefault(env_id, OrderedDict())
            refs = [
                self._reference(frame, fingerprint, recent)
                for frame, fingerprint in zip((*obs[i], *next_obs[i]), row, strict=True)
            ]
            if slot < self._size:
                self._release(self._refs[slot].ravel().tolist())
            self._refs[slot] = np.reshape(refs, (2, self.stack))
        self._action[slots] = transitions["action"][skip:]
        self._reward[slots] = transitions["reward"][skip:]
        self._discount[slots] = transitions["discount"][skip:]
        self._cursor = (self._cursor + count - skip) % self.capacity
        self._size = min(self._size + count - skip, self.capacity)
        return slots

    def get(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The batch fields at `indices`, stacks rebuilt from the pool (copies).

        Args:
            indices: Slots ``< len(storage)``.

        Returns:
            The batch fields, by name (obs and next_obs ``[len(indices), stack, ...]``).
        """
        refs = self._refs.take(indices, axis=0)
        return {
            "obs": self._frames.take(refs[:, 0], axis=0),
            "action": self._action.take(indices, axis=0),
            "reward": self._reward.take(indices, axis=0),
            "discount": self._discount.take(indices, axis=0),
            "next_obs": self._frames.take(refs[:, 1], axis=0),
        }

    def _check_stacks(self, name: str, value: np.ndarray) -> np.ndarray:
        value = np.asarray(value)
        if value.shape[1:] != self.observation_shape:
            raise ValueError(
                f"{name}: stacks of shape {value.shape[1:]} do not fit this storage's "
                f"stack={self.stack} frames of shape {self.frame_shape}"
            )
        return value.astype(self.observation_dtype, copy=False)

    def _fingerprints(self, stacks: np.ndarray) -> np.ndarray:
        """A 64-bit linear hash of every frame of `stacks` ([t, stack, ...] -> [t, stack])."""
        flat = stacks.reshape(*stacks.shape[:2], -1).view(np.uint8)
        padding = (-flat.shape[-1]) % 8
        if padding:
            flat = np.pad(flat, ((0, 0), (0, 0), (0, padding)))
        return np.ascontiguousarray(flat).view(np.uint64) @ self._hash_weights

    def _reference(
        self, frame: np.ndarray, fingerprint: int, recent: OrderedDict[int, tuple[int, int]]
    ) -> int:
        """Pool slot holding `frame` (reused when one of the env's recent frames), refcount +1."""
        hit = recent.get(fingerprint)  # valid while its generation holds (not freed since)
        if (
            hit is not None
            and self._generation[hit[0]] == hit[1]
            and self._frames[hit[0]].tobytes() == frame.tobytes()
        ):
            slot = hit[0]
        else:
            slot = self._allocate()
            self._frames[slot] = frame
            recent[fingerprint] = (slot, int(self._generation[slot]))
        recent.move_to_end(fingerprint)
        if len(recent) > self.window:
            recent.popitem(last=False)
        self._refcount[slot] += 1
        return slot

    def _allocate(self) -> int:
        if self._num_free:
            self._num_free -= 1
            slot = int(self._free[self._num_free])
        else:
            if self._high_water == len(self._frames):
                self._grow(len(self._frames) + len(self._frames) // 2 + 1)
            slot = self._high_water
            self._high_water += 1
        return slot

    def _release(self, refs: list[int]) -> None:
        for slot in refs:
            self._refcount[slot] -= 1
            if self._refcount[slot] == 0:
                self._generation[slot] += 1
                self._free[self._num_free] = slot
                self._num_free += 1

    def _grow(self, size: int) -> None:
        for name in (*_POOL_FIELDS, "free"):
            old = getattr(self, f"_{name}")
            new = np.zeros((size, *old.shape[1:]), dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, f"_{name}", new)

    def state_dict(self) -> dict[str, Any]:
        """Cursor, size, the used part of the pool and the filled transition rows (copies).

        The per-env match windows are a cache and are not saved: after loading, the first
        frames of each env are stored anew.
        """
        used, size = self._high_water, self._size
        return {
            "cursor": self._cursor,
            "size": size,
            "frames": self._frames[:used].copy(),
            "refcount": self._refcount[:used].copy(),
            "generation": self._generation[:used].copy(),
            "free": self._free[: self._num_free].copy(),
            "refs": self._refs[:size].copy(),
            "action": self._action[:size].copy(),
            "reward": self._reward[:size].copy(),
            "discount": self._discount[:size].copy(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what `state_dict` returned into a storage built with the same arguments.

        Args:
            state: What ``state_dict()`` returned.

        Raises:
            ValueError: If the saved size, frame shape or a field's shape does not fit this storage.
        """
        size, used = int(state["size"]), len(state["frames"])
        if not 0 <= size <= self.capacity:
            raise ValueError(f"state: size {size} does not fit capacity {self.capacity}")
        frames = np.asarray(state["frames"])
        if frames.shape[1:] != self.frame_shape:
            raise ValueError(f"state: frames of shape {frames.shape[1:]}, not {self.frame_shape}")
        if used > len(self._frames):
            self._grow(used)
        for name in _POOL_FIELDS:
            getattr(self, f"_{name}")[:used] = np.asarray(state[name])
        self._refcount[used:] = 0
        free = np.asarray(state["free"], dtype=np.int64)
        self._free[: len(free)] = free
        self._num_free, self._high_water = len(free), used
        for name in ("refs", "action", "reward", "discount"):
            saved = np.asarray(state[name])
            target = getattr(self, f"_{name}")
            if saved.shape != (size, *target.shape[1:]):
                raise ValueError(f"state: field {name!r} has shape {saved.shape}")
            target[:size] = saved
        self._cursor, self._size = int(state["cursor"]), size
        self._recent = {}


def _check_positive_int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value}")
