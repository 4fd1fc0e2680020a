"""Learning curves compared across runs: steps to a threshold (censored when never reached),
the curve's mean level, interpolation onto a common grid, and bands across runs."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dqnlib.experiments._common import check_confidence, check_reps, float_1d, percentile_bounds

BAND_KINDS = ("iqr", "minmax", "ci")
_BLOCK_ELEMENTS = 1 << 22  # the "ci" band resamples this many values at a time at most


def _curve(steps: ArrayLike, values: ArrayLike, *, strict: bool) -> tuple[np.ndarray, np.ndarray]:
    """One run's curve checked: same lengths, steps non-decreasing (increasing if strict)."""
    steps, values = float_1d(steps, "steps"), float_1d(values, "values")
    if steps.size != values.size:
        raise ValueError(f"steps and values differ in length: {steps.size} vs {values.size}")
    gaps = np.diff(steps)
    if strict and (gaps <= 0).any():
        raise ValueError("steps must be strictly increasing")
    if (gaps < 0).any():
        raise ValueError("steps must be non-decreasing")
    return steps, values


def steps_to_threshold(
    steps: ArrayLike, values: ArrayLike, threshold: float, budget: int
) -> tuple[float, bool]:
    """(first step with value >= threshold, True), or (budget, False) when censored.

    Censored means the run never reached the threshold at a step within its budget; steps past
    ``budget`` are not counted. The caller keeps a censored run as censored, not dropped.

    Args:
        steps: The curve's env steps, non-decreasing.
        values: The curve's values, same length.
        threshold: The value to reach.
        budget: The run's step budget (>= 0).

    Raises:
        ValueError: If the curve is malformed, ``threshold`` is NaN or ``budget`` < 0.
    """
    steps, values = _curve(steps, values, strict=False)
    if np.isnan(threshold):
        raise ValueError("threshold is NaN")
    if not budget >= 0:
        raise ValueError(f"budget must be >= 0, got {budget!r}")
    hit = (values >= threshold) & (steps <= budget)
    if hit.any():
        return float(steps[np.argmax(hit)]), True
    return float(budget), False


def normalised_area(steps: ArrayLike, values: ArrayLike) -> float:
    """The trapezoid area under the curve over its step span: its mean level in value units.

    Args:
        steps: The curve's env steps, non-decreasing.
        values: The curve's values, same length.

    Returns:
        The area divided by the step span (the single value for a one-point curve).

    Raises:
        ValueError: If the curve is malformed or several points span no steps.
    """
    steps, values = _curve(steps, values, strict=False)
    if steps.size == 1:
        return float(values[0])
    span = steps[-1] - steps[0]
    if span <= 0:
        raise ValueError("steps span nothing: a curve of several points needs last > first")
    area = np.sum(np.diff(steps) * (values[1:] + values[:-1]) / 2.0)
    return float(area / span)


def to_grid(steps: ArrayLike, values: ArrayLike, grid: ArrayLike) -> np.ndarray:
    """One run's curve linearly interpolated onto ``grid``; NaN outside its step range.

    Args:
        steps: The curve's steps, strictly increasing.
        values: The curve's values, same length.
        grid: The points to interpolate at.

    Returns:
        float array, ``grid``'s length.

    Raises:
        ValueError: If the curve is malformed or its steps are not strictly increasing.
    """
    steps, values = _curve(steps, values, strict=True)
    points = float_1d(grid, "grid", allow_inf=True)
    return np.interp(points, steps, values, left=np.nan, right=np.nan)


def _iqr_band(curves: np.ndarray, reps: int, confidence: float, seed: int) -> np.ndarray:
    low, high = np.nanpercentile(curves, [25.0, 75.0], axis=0)
    return np.stack([np.nanmedian(curves, axis=0), low, high])


def _minmax_band(curves: np.ndarray, reps: int, confidence: float, seed: int) -> np.ndarray:
    centre = np.nanmean(curves, axis=0)
    return np.stack([centre, np.nanmin(curves, axis=0), np.nanmax(curves, axis=0)])


def _resampled_means(packed: np.ndarray, counts: np.ndarray, uniform: np.ndarray) -> np.ndarray:
    """Bootstrap means per column, drawing ``counts[j]`` of column j's leading (present) runs."""
    runs, width = packed.shape
    idx = np.minimum((uniform[:, :, None] * counts).astype(np.intp), counts - 1)
    picked = packed[idx, np.arange(width)]
    used = np.arange(runs)[:, None] < counts
    return np.where(used, picked, 0.0).sum(axis=1) / counts


def _ci_band(curves: np.ndarray, reps: int, confidence: float, seed: int) -> np.ndarray:
    """Mean and the percentile bootstrap CI of the mean over runs, at every grid point.

    One uniform draw per (replicate, run) is shared by all points, so where no run is missing
    whole curves are resampled; at a point with missing runs its present runs are resampled.
    """
    runs, points = curves.shape
    present = ~np.isnan(curves)
    order = np.argsort(~present, axis=0, kind="stable")
    packed = np.take_along_axis(curves, order, axis=0)
    counts = present.sum(axis=0)
    uniform = np.random.default_rng(seed).random((reps, runs))
    means = np.empty((reps, points))
    width = max(1, _BLOCK_ELEMENTS // (reps * runs))
    for start in range(0, points, width):
        cols = slice(start, start + width)
        means[:, cols] = _resampled_means(packed[:, cols], counts[cols], uniform)
    low, high = percentile_bounds(means, confidence)
    return np.stack([np.nanmean(curves, axis=0), low, high])


_BANDS = {"iqr": _iqr_band, "minmax": _minmax_band, "ci": _ci_band}


def band(
    curves: np.ndarray,
    kind: str,
    *,
    reps: int = 1000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, low, high) per grid point of ``curves`` ``[runs, points]``, NaNs ignored.

    "iqr": median and the 25th/75th percentiles; "minmax": mean, min and max; "ci": mean and
    the percentile bootstrap CI of the mean over runs. A point where no run has a value is NaN.

    Args:
        curves: ``[runs, points]``, NaN where a run has no value.
        kind: "iqr", "minmax" or "ci".
        reps: Bootstrap replicates of "ci" (>= 1).
        confidence: The "ci" band's level, in (0, 1).
        seed: The "ci" bootstrap's seed.

    Returns:
        Centre, low and high, each ``[points]``.

    Raises:
        ValueError: If ``kind`` is unknown, ``reps`` or ``confidence`` is out of range, or
            ``curves`` is not 2-D, empty, or holds inf.
    """
    if kind not in _BANDS:
        raise ValueError(f"kind must be one of 'iqr', 'minmax', 'ci', got {kind!r}")
    check_reps(reps)
    check_confidence(confidence)
    array = np.asarray(curves, dtype=float)
    if array.ndim != 2 or 0 in array.shape:
        raise ValueError(f"curves must be [runs, points] with both > 0, got shape {array.shape}")
    if np.isinf(array).any():
        raise ValueError("curves holds inf")
    out = np.full((3, array.shape[1]), np.nan)
    filled = ~np.isnan(array).all(axis=0)
    if filled.any():
        out[:, filled] = _BANDS[kind](array[:, filled], reps, confidence, seed)
    return out[0], out[1], out[2]
