"""Compressing a block's large arrays (pixel observations) on the way from an actor to a
replay shard, with lz4 (``pip install dqnlib[distributed]``)."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

#: Arrays smaller than this travel as they are: compressing them saves nothing worth a call.
MIN_BYTES = 4096


@dataclass(frozen=True)
class Packed:
    """An array compressed by ``codec``, with what it takes to rebuild it.

    Args:
        codec: The compressor of ``data`` ("lz4").
        dtype: The array's dtype as ``numpy.dtype.str`` gives it (e.g. "|u1").
        shape: The array's shape.
        data: The compressed bytes of the array (C order).
    """

    codec: str
    dtype: str
    shape: tuple[int, ...]
    data: bytes

    @property
    def nbytes(self) -> int:
        """Bytes on the wire."""
        return len(self.data)


def lz4_available() -> bool:
    """Whether lz4 can be imported here."""
    return importlib.util.find_spec("lz4") is not None


def choose_codec(setting: str) -> str:
    """The codec ``distributed.compress`` asks for on this machine: ``lz4``, ``lz4-uint8``
    (``auto`` with lz4 installed: pixel arrays only) or ``none``; ``lz4`` without lz4
    installed raises ``ValueError``.

    Args:
        setting: ``distributed.compress``: "auto", "lz4" or "none".

    Returns:
        "lz4" (every array of ``MIN_BYTES`` or more), "lz4-uint8" (only the uint8 ones of that
            size) or "none".

    Raises:
        ValueError: If ``setting`` is "lz4" and lz4 is not installed, or is none of the three.
    """
    if setting == "none":
        return "none"
    if setting == "lz4":
        if not lz4_available():
            raise ValueError(
                "distributed.compress is 'lz4' but lz4 is not installed: pip "
                "install 'dqnlib[distributed]' or set distributed.compress=none"
            )
        return "lz4"
    if setting == "auto":
        return "lz4-uint8" if lz4_available() else "none"
    raise ValueError(f"distributed.compress must be 'auto', 'lz4' or 'none', got {setting!r}")


def _wanted(array: np.ndarray, codec: str) -> bool:
    if codec == "none" or array.nbytes < MIN_BYTES:
        return False
    return codec == "lz4" or array.dtype == np.uint8


def pack(transitions: Mapping[str, np.ndarray], codec: str) -> dict[str, np.ndarray | Packed]:
    """``transitions`` with every array the codec takes replaced by its ``Packed`` form.

    Args:
        transitions: Arrays by name.
        codec: A ``choose_codec`` result: "none", "lz4" or "lz4-uint8".

    Returns:
        A new dict: the arrays of ``MIN_BYTES`` or more that the codec takes as ``Packed``,
            the others as they are.
    """
    if codec == "none":
        return dict(transitions)
    import lz4.frame

    out: dict[str, np.ndarray | Packed] = {}
    for key, array in transitions.items():
        if _wanted(array, codec):
            data = lz4.frame.compress(np.ascontiguousarray(array).tobytes())
            out[key] = Packed("lz4", array.dtype.str, tuple(array.shape), data)
        else:
            out[key] = array
    return out


def unpack(transitions: Mapping[str, np.ndarray | Packed]) -> dict[str, np.ndarray]:
    """The arrays ``pack`` was given.

    Args:
        transitions: Arrays by name, each an array or ``Packed``.

    Returns:
        A new dict of arrays; those that were packed are decompressed (read-only: they view
            the decompressed bytes).
    """
    out: dict[str, np.ndarray] = {}
    for key, value in transitions.items():
        if isinstance(value, Packed):
            import lz4.frame

            raw = lz4.frame.decompress(value.data)
            out[key] = np.frombuffer(raw, dtype=np.dtype(value.dtype)).reshape(value.shape)
        else:
            out[key] = value
    return out


def wire_bytes(transitions: Mapping[str, np.ndarray | Packed]) -> int:
    """Bytes of the arrays (packed or not) a block carries.

    Args:
        transitions: A block's arrays by name, each an array or ``Packed``.

    Returns:
        The sum of their ``nbytes`` (a ``Packed`` one's compressed size).
    """
    return sum(int(value.nbytes) for value in transitions.values())
