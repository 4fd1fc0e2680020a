"""Observation spaces: how each gymnasium space is stored in replay and handed to a network.

Every observation becomes one numpy array per env (``ObservationLayout.encode``):

- ``Box``: its own shape and dtype, except floating dtypes, which are cast once to float32
  (the networks' dtype); integer and bool boxes (uint8 pixels) keep theirs.
- ``Discrete``: one int64 (the value itself, ``start`` included; the network one-hot encodes it).
- ``MultiDiscrete``: its int64 vector; ``MultiBinary``: its int8 bits.
- ``Dict`` and ``Tuple`` (nested too): a numpy *structured* array, one field per leaf entry in
  the leaf's own stored dtype (uint8 images stay uint8), named by its path (``"camera"``,
  ``"arm.joints"``, ``"0"`` for a Tuple's first entry). Replay, n-step windows and checkpoints
  handle it as any other array; ``as_tensors`` hands the network a ``dict`` of tensors.

A ``Dict`` entry named ``action_mask`` (``MASK_KEY``) is the legal-action mask of that step
(True or 1 = allowed): acting, evaluation and the targets respect it. ``InfoActionMask`` moves
an env's ``info["action_mask"]`` into such an entry. Spaces that cannot be encoded (``Text``,
``Graph``, ``Sequence``, ``OneOf``, or a space type gymnasium does not define) are refused by
``observation_layout`` with a ``SpaceError`` naming them.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

MASK_KEY = "action_mask"
"""The ``Dict`` observation entry that holds the legal-action mask."""

Observation = torch.Tensor | dict[str, torch.Tensor]
"""What a network receives: one tensor, or one per entry of a ``Dict``/``Tuple`` space."""

_LEAVES = (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete, gym.spaces.MultiBinary)


class SpaceError(ValueError):
    """An observation or action space the library cannot encode; the message names it."""


def leaf_dtype(space: gym.Space) -> tuple[tuple[int, ...], np.dtype]:
    """The stored (shape, dtype) of one leaf space (see the module docstring).

    Args:
        space: A Box, Discrete, MultiDiscrete or MultiBinary space.

    Returns:
        The stored shape and dtype.

    Raises:
        SpaceError: If the space is of another type or a Box is not numeric.
    """
    if isinstance(space, gym.spaces.Box):
        dtype = np.dtype(space.dtype)
        if dtype.kind not in "biuf":
            raise SpaceError(f"observation space {space} has dtype {dtype}, which is not numeric")
        return tuple(space.shape), np.dtype(np.float32) if dtype.kind == "f" else dtype
    if isinstance(space, gym.spaces.Discrete):
        return (), np.dtype(np.int64)
    if isinstance(space, gym.spaces.MultiDiscrete):
        return tuple(space.shape), np.dtype(np.int64)
    if isinstance(space, gym.spaces.MultiBinary):
        return tuple(space.shape), np.dtype(np.int8)
    raise SpaceError(_refusal(space))


def _refusal(space: gym.Space) -> str:
    return (
        f"observation space {type(space).__name__} ({space}) cannot be encoded: supported are "
        "Box, Discrete, MultiDiscrete, MultiBinary and Dict/Tuple of them"
    )


def leaves(space: gym.Space, prefix: str = "") -> Iterator[tuple[str, gym.Space]]:
    """The leaf entries of a ``Dict``/``Tuple`` space as (path, space), in the space's order.

    Args:
        space: The space.
        prefix: The path of ``space`` itself ("" at the top).

    Yields:
        ``(path, leaf space)`` pairs (one, with path ``prefix``, for a leaf space).

    Raises:
        SpaceError: If an entry cannot be encoded or its name contains '.'.
    """
    if isinstance(space, gym.spaces.Dict):
        items: Any = space.spaces.items()
    elif isinstance(space, gym.spaces.Tuple):
        items = ((str(i), sub) for i, sub in enumerate(space.spaces))
    elif isinstance(space, _LEAVES):
        yield prefix, space
        return
    else:
        raise SpaceError(_refusal(space))
    for name, sub in items:
        name = str(name)
        if "." in name:
            raise SpaceError(f"observation entry {name!r}: entry names may not contain '.'")
        yield from leaves(sub, f"{prefix}.{name}" if prefix else name)


def _leaf_values(obs: Any, space: gym.Space, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """The leaf values of one (possibly batched) Dict/Tuple observation, matching ``leaves``."""
    if isinstance(space, gym.spaces.Dict):
        for name, sub in space.spaces.items():
            path = f"{prefix}.{name}" if prefix else str(name)
            yield from _leaf_values(obs[name], sub, path)
    elif isinstance(space, gym.spaces.Tuple):
        for i, sub in enumerate(space.spaces):
            yield from _leaf_values(obs[i], sub, f"{prefix}.{i}" if prefix else str(i))
    else:
        yield prefix, obs


@dataclass(frozen=True)
class ObservationLayout:
    """How observations of ``space`` are stored: ``shape`` and ``dtype`` per observation
    (``dtype`` is structured, with ``shape == ()``, for Dict/Tuple spaces), and ``entries``:
    the leaf spaces by field name (one entry named ``""`` for a leaf space).

    Args:
        space: The observation space.
        shape: The stored shape of one observation (``()`` for a structured one).
        dtype: The stored dtype (structured for Dict/Tuple spaces).
        entries: ``(field name, leaf space)`` pairs.
    """

    space: gym.Space
    shape: tuple[int, ...]
    dtype: np.dtype
    entries: tuple[tuple[str, gym.Space], ...]

    @property
    def structured(self) -> bool:
        """Whether observations are structured arrays (a Dict or Tuple space)."""
        return self.dtype.names is not None

    @property
    def has_mask(self) -> bool:
        """Whether observations carry an ``action_mask`` entry."""
        return self.structured and MASK_KEY in self.dtype.names

    @property
    def cast(self) -> dict[str, str]:
        """The entries whose dtype is changed on the way in: ``{name: "float64 -> float32"}``."""
        out = {}
        for name, space in self.entries:
            _, stored = leaf_dtype(space)
            if np.dtype(space.dtype) != stored and isinstance(space, gym.spaces.Box):
                out[name] = f"{np.dtype(space.dtype)} -> {stored}"
        return out

    def encode(self, batch: Any) -> np.ndarray:
        """A batch of observations as the vector env hands them (an array, or a dict/tuple of
        arrays with a leading env dim) -> one array of ``dtype``, leading dim the batch.

        Args:
            batch: Observations with a leading env dim, as the vector env gives them.

        Returns:
            One array of ``dtype``, ``[batch, *shape]``.
        """
        if not self.structured:
            return np.asarray(batch, dtype=self.dtype)
        values = dict(_leaf_values(batch, self.space))
        out = np.zeros(len(next(iter(values.values()))), dtype=self.dtype)  # padding: zeros
        for name in self.dtype.names:
            out[name] = values[name]
        return out

    def encode_one(self, obs: Any) -> np.ndarray:
        """One observation (as ``env.step`` returns it) -> a batch of one, as ``encode``.

        Args:
            obs: One observation.

        Returns:
            An array of ``dtype``, ``[1, *shape]``.
        """
        if not self.structured:
            return np.asarray(obs, dtype=self.dtype)[None]
        out = np.zeros(1, dtype=self.dtype)
        for name, value in _leaf_values(obs, self.space):
            out[name][0] = value
        return out

    def nonfinite(self, batch: np.ndarray) -> np.ndarray:
        """Per row: whether any floating entry holds a NaN or an infinity.

        Args:
            batch: An encoded batch.

        Returns:
            ``[batch]`` bool.
        """
        bad = np.zeros(len(batch), dtype=bool)
        for _, array in self.fields(batch):
            if array.dtype.kind == "f":
                bad |= ~np.isfinite(array).reshape(len(array), -1).all(axis=1)
        return bad

    def fields(self, batch: np.ndarray) -> Iterator[tuple[str, np.ndarray]]:
        """(name, array) per entry of an encoded batch (``""`` and the batch for a leaf).

        Args:
            batch: An encoded batch.

        Yields:
            ``(name, array)`` per entry.
        """
        if not self.structured:
            yield "", batch
            return
        for name in self.dtype.names:
            yield name, batch[name]


def observation_layout(space: gym.Space) -> ObservationLayout:
    """The layout of ``space``; raises ``SpaceError`` naming a space it cannot encode.

    Args:
        space: The observation space.

    Returns:
        Its layout.

    Raises:
        SpaceError: If the space (or an entry) cannot be encoded, has no entries, or has a malformed
            ``action_mask`` entry.
    """
    if not isinstance(space, (*_LEAVES, gym.spaces.Dict, gym.spaces.Tuple)):
        raise SpaceError(_refusal(space))
    entries = tuple(leaves(space))
    if not entries:
        raise SpaceError(f"observation space {space} has no entries")
    if isinstance(space, _LEAVES):
        shape, dtype = leaf_dtype(space)
        return ObservationLayout(space, shape, dtype, entries)
    fields = []
    for name, leaf in entries:
        shape, dtype = leaf_dtype(leaf)
        fields.append((name, dtype, shape))
    if MASK_KEY in dict(entries):
        _check_mask_space(dict(entries)[MASK_KEY])
    return ObservationLayout(space, (), np.dtype(fields, align=True), entries)


def _check_mask_space(space: gym.Space) -> None:
    if not (isinstance(space, (gym.spaces.MultiBinary, gym.spaces.Box)) and len(space.shape) == 1):
        raise SpaceError(
            f"observation entry {MASK_KEY!r} must be a MultiBinary(n_actions) or a 1-D Box of "
            f"0/1 values, got {space}"
        )


def to_tensor(array: Any, device: torch.device | str = "cpu") -> torch.Tensor:
    """``torch.as_tensor(array, device=device)``; a numpy array bound for the CPU goes through
    ``torch.from_numpy`` (the same shared memory, a quarter of the call's cost).

    Args:
        array: An array or anything ``torch.as_tensor`` takes.
        device: The tensor's device.

    Returns:
        The tensor (sharing memory where torch can; a read-only array, as Ray's object store
        hands batches out, is copied first: a tensor may be written to).
    """
    if type(array) is np.ndarray and not array.flags.writeable:
        array = array.copy()
    if type(array) is np.ndarray and (device == "cpu" or getattr(device, "type", None) == "cpu"):
        try:
            return torch.from_numpy(array)
        except (TypeError, ValueError):  # a dtype or layout from_numpy refuses
            pass
    return torch.as_tensor(array, device=device)


def as_tensors(obs: Any, device: torch.device | str = "cpu") -> Observation:
    """An encoded batch (array or structured array), or a dict of per-entry arrays -> what the
    network takes: one tensor, or a dict of tensors by entry name.

    Args:
        obs: An encoded batch, or a dict of per-entry arrays.
        device: The tensors' device.

    Returns:
        A tensor, or a dict of tensors by entry name.
    """
    if type(obs) is np.ndarray and obs.dtype.names is None:  # the common case, first
        return to_tensor(obs, device)
    if isinstance(obs, Mapping):
        return {str(k): torch.as_tensor(np.asarray(v), device=device) for k, v in obs.items()}
    if isinstance(obs, np.ndarray) and obs.dtype.names is not None:
        return {
            name: torch.as_tensor(np.ascontiguousarray(obs[name]), device=device)
            for name in obs.dtype.names
        }
    return torch.as_tensor(obs, device=device)


def mask_of(obs: Any) -> np.ndarray | None:
    """The ``action_mask`` entry of an encoded batch (bool ``[batch, n_actions]``), or None.

    Args:
        obs: An encoded batch (structured array) or a dict of per-entry arrays.

    Returns:
        The mask as bool ``[batch, n_actions]``, or None without an ``action_mask`` entry.
    """
    if isinstance(obs, np.ndarray):
        names = obs.dtype.names
        return None if names is None or MASK_KEY not in names else obs[MASK_KEY].astype(bool)
    if isinstance(obs, Mapping) and MASK_KEY in obs:
        return np.asarray(obs[MASK_KEY]).astype(bool)
    return None


def action_offset(action_space: gym.Space) -> int | np.ndarray | None:
    """What to add to the agent's action indices 0..n-1 for ``action_space`` (its
    ``start``: an int for Discrete, an array for MultiDiscrete), or None when it is 0.

    Args:
        action_space: The env's action space.

    Returns:
        The offset, or None.
    """
    start = getattr(action_space, "start", None)
    if start is None or not np.any(start):
        return None
    return int(start) if np.ndim(start) == 0 else np.asarray(start)


def space_record(space: gym.Space) -> dict[str, Any]:
    """A JSON-able description of an observation space, enough to rebuild its network.

    Args:
        space: A supported observation space.

    Returns:
        The record (type, shape/n/nvec/start/dtype, nested entries).

    Raises:
        SpaceError: If the space is not supported.
    """
    if isinstance(space, gym.spaces.Dict):
        return {"type": "Dict", "entries": [[k, space_record(s)] for k, s in space.spaces.items()]}
    if isinstance(space, gym.spaces.Tuple):
        return {"type": "Tuple", "entries": [space_record(s) for s in space.spaces]}
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, gym.spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist(), "start": space.start.tolist()}
    if isinstance(space, gym.spaces.MultiBinary):
        return {"type": "MultiBinary", "shape": list(space.shape)}
    if isinstance(space, gym.spaces.Box):
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype)}
    raise SpaceError(_refusal(space))


def space_from_record(record: Mapping[str, Any]) -> gym.Space:
    """Rebuild a space from ``space_record`` (Box bounds: [0, 255] for uint8, else unbounded).

    Args:
        record: What ``space_record`` returned.

    Returns:
        The space.

    Raises:
        SpaceError: If the type is unknown or a Box dtype is not numeric.
    """
    kind = record["type"]
    if kind == "Dict":
        return gym.spaces.Dict({str(k): space_from_record(s) for k, s in record["entries"]})
    if kind == "Tuple":
        return gym.spaces.Tuple([space_from_record(s) for s in record["entries"]])
    if kind == "Discrete":
        return gym.spaces.Discrete(int(record["n"]), start=int(record["start"]))
    if kind == "MultiDiscrete":
        return gym.spaces.MultiDiscrete(record["nvec"], start=record["start"])
    if kind == "MultiBinary":
        return gym.spaces.MultiBinary([int(d) for d in record["shape"]])
    if kind == "Box":
        dtype = np.dtype(record["dtype"])
        if dtype.kind not in "biuf":
            raise SpaceError(f"Box dtype {dtype} is not numeric")
        if dtype == np.uint8:
            low, high = 0, 255
        elif dtype.kind == "b":
            low, high = 0, 1
        elif dtype.kind in "iu":
            info = np.iinfo(dtype)
            low, high = info.min, info.max
        else:
            low, high = -np.inf, np.inf
        return gym.spaces.Box(low, high, shape=tuple(int(d) for d in record["shape"]), dtype=dtype)
    raise SpaceError(f"unknown observation space type {kind!r} in the record")
