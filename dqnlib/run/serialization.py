"""Safe files for state dicts: only tensors and plain data, loaded with ``weights_only=True``.

State dicts in dqnlib hold numpy arrays and numpy random states. ``torch.load`` with
``weights_only=True`` refuses numpy objects (and anything else that would need arbitrary
unpickling), so arrays are stored as tensors tagged with their dtype and come back as arrays.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

_ARRAY = "__ndarray__"
_TEXT = "__ndarray_text__"
_STRUCT = "__ndarray_fields__"


def _dtype_record(dtype: np.dtype) -> dict[str, Any]:
    """A structured dtype as plain data: names, (base dtype, shape) per field, offsets, size."""
    fields = [dtype.fields[name] for name in dtype.names]
    return {
        "names": list(dtype.names),
        "formats": [[f[0].base.str, list(f[0].shape)] for f in fields],
        "offsets": [int(f[1]) for f in fields],
        "itemsize": int(dtype.itemsize),
        "aligned": bool(dtype.isalignedstruct),
    }


def _dtype_from_record(record: dict[str, Any]) -> np.dtype:
    formats = [np.dtype((np.dtype(base), tuple(shape))) for base, shape in record["formats"]]
    for fmt in formats:
        if fmt.base.kind not in "biuf":
            raise ValueError(f"a saved structured array has a field of dtype {fmt.base}")
    layout = {
        "names": record["names"],
        "formats": formats,
        "offsets": record["offsets"],
        "itemsize": record["itemsize"],
    }
    return np.dtype(layout, align=bool(record.get("aligned", False)))


def _saved_tensor(array: np.ndarray, dtypes: dict[int, str]) -> torch.Tensor:
    """A tensor sharing ``array``'s memory, only to be saved. ``torch.save`` refuses two
    tensors that start at one address with different dtypes (arrays unpickled from one
    buffer, as Ray hands a replay shard's state out, can; so can empty arrays), so such an
    array is copied; ``dtypes`` records the address of every array shared so far. A read-only
    array is shared without torch's warning about writing to it: nothing writes to it."""
    array = np.ascontiguousarray(array)
    address = array.__array_interface__["data"][0]
    if dtypes.setdefault(address, array.dtype.str) != array.dtype.str or array.size == 0:
        array = array.copy()
        dtypes.setdefault(array.__array_interface__["data"][0], array.dtype.str)
    if array.flags.writeable:
        return torch.from_numpy(array)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
        return torch.from_numpy(array)


def to_safe(obj: Any) -> Any:
    """Convert numpy arrays and scalars inside ``obj`` to tensors or plain values."""
    return _to_safe(obj, {})


def _to_safe(obj: Any, dtypes: dict[int, str]) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "biuf":
            return {_ARRAY: _saved_tensor(obj, dtypes), "dtype": obj.dtype.str}
        if obj.dtype.kind in "USO":
            return {_TEXT: obj.tolist(), "dtype": obj.dtype.str, "shape": list(obj.shape)}
        if obj.dtype.names is not None:  # a structured array (Dict/Tuple observations)
            fields = {
                name: _to_safe(np.ascontiguousarray(obj[name]), dtypes) for name in obj.dtype.names
            }
            return {_STRUCT: fields, "dtype": _dtype_record(obj.dtype), "shape": list(obj.shape)}
        raise TypeError(f"cannot save an array of dtype {obj.dtype}")
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {key: _to_safe(value, dtypes) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_safe(value, dtypes) for value in obj]
    if obj is None or isinstance(obj, (bool, int, float, str, torch.Tensor)):
        return obj
    raise TypeError(f"cannot save an object of type {type(obj).__name__}: {obj!r}")


def from_safe(obj: Any) -> Any:
    """Invert ``to_safe``: tagged tensors become numpy arrays again."""
    if isinstance(obj, dict):
        if _ARRAY in obj:
            return obj[_ARRAY].numpy().astype(np.dtype(obj["dtype"]), copy=False)
        if _STRUCT in obj:
            out = np.zeros(tuple(obj["shape"]), dtype=_dtype_from_record(obj["dtype"]))
            for name, value in obj[_STRUCT].items():
                out[name] = from_safe(value)
            return out
        if _TEXT in obj:
            dtype = np.dtype(obj["dtype"])
            return np.array(obj[_TEXT], dtype=dtype).reshape(obj["shape"])
        return {key: from_safe(value) for key, value in obj.items()}
    if isinstance(obj, list):
        return [from_safe(value) for value in obj]
    return obj


def dumps(obj: Any) -> bytes:
    """Serialise ``obj`` (after ``to_safe``) to bytes with ``torch.save``."""
    buffer = io.BytesIO()
    torch.save(to_safe(obj), buffer)
    return buffer.getvalue()


def loads(data: bytes, source: str | Path = "<bytes>") -> Any:
    """Load bytes written by ``dumps``; anything that needs arbitrary unpickling is refused."""
    try:
        payload = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many kinds of errors for a bad file
        lines = str(err).strip().splitlines()
        reason = lines[0] if lines else type(err).__name__
        if "weights_only" in str(err) or "Weights only" in reason:
            reason = "it holds Python objects, which dqnlib never unpickles"
        raise ValueError(
            f"{source}: refused to load (not a dqnlib state file, corrupt, or holding objects "
            f"that would need unpickling): {reason}"
        ) from None
    return from_safe(payload)
