"""Encoded observations handed to a network: as tensors, and their legal-action masks."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from dqnlib.spaces.layout import MASK_KEY

Observation = torch.Tensor | dict[str, torch.Tensor]
"""What a network receives: one tensor, or one per entry of a ``Dict``/``Tuple`` space."""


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
