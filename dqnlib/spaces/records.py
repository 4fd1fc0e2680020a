"""Observation spaces as JSON records (saved with a model) and rebuilt from them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from dqnlib.spaces.layout import SpaceError, refusal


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
    raise SpaceError(refusal(space))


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
