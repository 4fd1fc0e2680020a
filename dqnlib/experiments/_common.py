"""What the aggregate statistics and the learning-curve helpers share: checked float
arrays, checked bootstrap settings, and the percentile interval of bootstrap replicates."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def float_1d(values: ArrayLike, name: str, *, allow_inf: bool = False) -> np.ndarray:
    """``values`` as a non-empty 1-D float array without NaN (nor inf unless allowed)."""
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    if array.size == 0:
        raise ValueError(f"{name} is empty")
    if np.isnan(array).any():
        raise ValueError(f"{name} holds NaN")
    if not allow_inf and np.isinf(array).any():
        raise ValueError(f"{name} holds inf")
    return array


def check_reps(reps: int) -> None:
    """Raise ``ValueError`` unless ``reps`` (bootstrap replicates) is an integer >= 1."""
    if isinstance(reps, bool) or not isinstance(reps, int | np.integer) or reps < 1:
        raise ValueError(f"reps must be an integer >= 1, got {reps!r}")


def check_confidence(confidence: float) -> None:
    """Raise ``ValueError`` unless ``confidence`` is in (0, 1)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def percentile_bounds(replicates: np.ndarray, confidence: float) -> np.ndarray:
    """The (1 - c) / 2 and (1 + c) / 2 quantiles of ``replicates`` along axis 0."""
    levels = [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0]
    return np.quantile(replicates, levels, axis=0)
