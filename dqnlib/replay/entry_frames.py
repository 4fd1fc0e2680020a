"""`EntryFrameStorage`: Dict observations whose one entry is a stack of frames, each frame kept
once (``FrameStorage``) and the other entries as arrays (``ArrayStorage``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.frame_storage import FrameStorage
from dqnlib.replay.storage import ArrayStorage


def is_frame_stack(shape: tuple[int, ...], dtype: np.dtype) -> bool:
    """Whether observations of ``shape`` and ``dtype`` are a stack of uint8 frames,
    ``(stack, H, W)`` or ``(stack, H, W, C)`` with the stack first and smallest (as
    ``FrameStackObservation`` gives them)."""
    return dtype == np.uint8 and len(shape) >= 3 and shape[0] < min(shape[1:3])


def frame_stack_entry(dtype: np.dtype) -> str | None:
    """The entry of a structured observation dtype that is a frame stack (``is_frame_stack``),
    when exactly one is; else None."""
    if dtype.names is None:
        return None
    found = [n for n in dtype.names if is_frame_stack(dtype[n].shape, dtype[n].base)]
    return found[0] if len(found) == 1 else None


class EntryFrameStorage:
    """A ``Storage`` of structured observations: entry ``entry`` (a frame stack) goes to a
    ``FrameStorage``, the other entries to an ``ArrayStorage``; ``get`` puts them back
    together, byte for byte what ``add`` was given. Both parts advance in step, so a slot is
    the same in each."""

    def __init__(
        self,
        capacity: int,
        observation_dtype: np.dtype,
        entry: str,
        *,
        action_shape: Sequence[int] = (),
        action_dtype: np.typing.DTypeLike = np.int64,
    ) -> None:
        dtype = np.dtype(observation_dtype)
        if dtype.names is None or entry not in dtype.names:
            raise ValueError(f"entry {entry!r} is not a field of {dtype}")
        self.capacity = int(capacity)
        self.observation_dtype, self.entry = dtype, entry
        self._others = [name for name in dtype.names if name != entry]
        self._rest_dtype = np.dtype([(n, dtype[n]) for n in self._others], align=True)
        frames = dtype[entry]
        self._frames = FrameStorage(
            capacity,
            frames.shape,
            frames.base,
            action_shape=action_shape,
            action_dtype=action_dtype,
        )
        self._rest = ArrayStorage(
            capacity, (), self._rest_dtype, action_shape=action_shape, action_dtype=action_dtype
        )

    def __len__(self) -> int:
        return len(self._rest)

    def nbytes(self) -> int:
        """Bytes touched: the frame pool and per-slot arrays plus the other entries' arrays."""
        per_slot = self._rest_dtype.itemsize * 2 + 8
        return self._frames.nbytes() + len(self._rest) * per_slot

    def _rest_of(self, obs: np.ndarray) -> np.ndarray:
        rest = np.zeros(len(obs), dtype=self._rest_dtype)
        for name in self._others:
            rest[name] = obs[name]
        return rest

    def add(self, transitions: Mapping[str, np.ndarray]) -> np.ndarray:
        """Store transitions (see ``Storage``); return their slots."""
        obs, next_obs = transitions["obs"], transitions["next_obs"]
        slots = self._rest.add(
            {**transitions, "obs": self._rest_of(obs), "next_obs": self._rest_of(next_obs)}
        )
        frame_slots = self._frames.add(
            {**transitions, "obs": obs[self.entry], "next_obs": next_obs[self.entry]}
        )
        if not np.array_equal(slots, frame_slots):
            raise RuntimeError("EntryFrameStorage: its two parts went out of step")
        return slots

    def get(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The batch fields at ``indices``, observations whole again."""
        rest, frames = self._rest.get(indices), self._frames.get(indices)
        out = dict(rest)
        for field in ("obs", "next_obs"):
            whole = np.zeros(len(indices), dtype=self.observation_dtype)
            whole[self.entry] = frames[field]
            for name in self._others:
                whole[name] = rest[field][name]
            out[field] = whole
        return out

    def state_dict(self) -> dict[str, Any]:
        """Both parts' states."""
        return {"frames": self._frames.state_dict(), "rest": self._rest.state_dict()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore both parts."""
        self._frames.load_state_dict(state["frames"])
        self._rest.load_state_dict(state["rest"])
