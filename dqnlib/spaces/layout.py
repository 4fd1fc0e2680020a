"""How an observation space is stored: each leaf space's shape and dtype, and the
``ObservationLayout`` of a whole space, ``Dict`` and ``Tuple`` spaces as structured arrays
(the package docstring, ``dqnlib.spaces``, lists the rules)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

MASK_KEY = "action_mask"
"""The ``Dict`` observation entry that holds the legal-action mask."""

ABSURD = 2.0**24
"""|value| above which a reward or observation is absurd, whatever came before: float32
(what the networks compute in) resolves steps of one only up to 2**24."""

_LEAVES = (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete, gym.spaces.MultiBinary)


class SpaceError(ValueError):
    """An observation or action space the library cannot encode; the message names it."""


def leaf_dtype(space: gym.Space) -> tuple[tuple[int, ...], np.dtype]:
    """The stored (shape, dtype) of one leaf space (see the package docstring).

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
    raise SpaceError(refusal(space))


def refusal(space: gym.Space) -> str:
    """The message that refuses a space the library cannot encode.

    Args:
        space: The space.

    Returns:
        One line naming the space and what is supported.
    """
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
        raise SpaceError(refusal(space))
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

    def all_sane(self, batch: np.ndarray) -> bool:
        """Whether every floating entry of an encoded batch is finite and at most ``ABSURD``
        in size: one sum of squares per floating field (``np.vdot``: below ``ABSURD**2`` it
        holds no NaN, no infinity and no absurd value; False may also be many large values
        or an overflow, and ``nonfinite`` and ``absurd`` then find the rows, if any).

        Args:
            batch: An encoded batch.

        Returns:
            True when no floating entry is a NaN, an infinity or absurd.
        """
        if batch.dtype.names is None:  # one leaf: the batch itself (no field loop per step)
            return batch.dtype.kind != "f" or float(np.vdot(batch, batch)) < ABSURD**2
        for _, array in self.fields(batch):
            if array.dtype.kind == "f" and not float(np.vdot(array, array)) < ABSURD**2:
                return False
        return True

    def absurd(self, batch: np.ndarray) -> np.ndarray:
        """Per row: whether any floating entry is finite and above ``ABSURD`` in size.

        Args:
            batch: An encoded batch.

        Returns:
            ``[batch]`` bool.
        """
        bad = np.zeros(len(batch), dtype=bool)
        for _, array in self.fields(batch):
            if array.dtype.kind == "f":
                rows = array.reshape(len(array), -1)
                bad |= (np.isfinite(rows) & (np.abs(rows) > ABSURD)).any(axis=1)
        return bad

    def first_entry(self, batch: np.ndarray, row: int, absurd: bool = False) -> tuple[str, float]:
        """The first non-finite (or, ``absurd``: absurd) floating entry of a row, named as
        ``[i, j]`` or ``'key'[i]``, and its value.

        Args:
            batch: An encoded batch.
            row: The row.
            absurd: Look for an absurd value instead of a non-finite one.

        Returns:
            The entry's name and value (``("", nan)`` when there is none).
        """
        for name, array in self.fields(batch):
            if array.dtype.kind != "f":
                continue
            values = array[row]
            hits = (
                np.isfinite(values) & (np.abs(values) > ABSURD) if absurd else ~np.isfinite(values)
            )
            if hits.any():
                index = tuple(int(i) for i in np.argwhere(hits)[0])
                where = f"[{', '.join(map(str, index))}]" if index else ""
                return (f"{name!r}{where}" if name else where or "[]"), float(values[index])
        return "", math.nan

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
        raise SpaceError(refusal(space))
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
