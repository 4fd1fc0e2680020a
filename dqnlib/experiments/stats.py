"""Aggregate statistics for comparing RL runs, as rliable defines them (Agarwal et al. 2021).

Scores are per task: a sequence of 1-D arrays, one per task (environment), each holding one
score per run (seed); tasks may hold different numbers of runs. Interval estimates come from a
stratified percentile bootstrap: each task's runs are resampled with replacement on their own,
so the set of tasks stays fixed and only run-to-run variation enters the interval. Beside them
sit helpers for learning curves: steps to a threshold (censored when never reached), the
curve's mean level, interpolation onto a common grid, and bands across runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike

Scores: TypeAlias = Sequence[ArrayLike]
Statistic: TypeAlias = Callable[[np.ndarray], float]

BAND_KINDS = ("iqr", "minmax", "ci")
_BLOCK_ELEMENTS = 1 << 22  # the "ci" band resamples this many values at a time at most


def _float_1d(values: ArrayLike, name: str, *, allow_inf: bool = False) -> np.ndarray:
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


def _flat(values: ArrayLike) -> np.ndarray:
    """All of ``values`` flattened, checked like a score array."""
    return _float_1d(np.asarray(values, dtype=float).ravel(), "values")


def _task_scores(scores: Scores) -> list[np.ndarray]:
    """``scores`` as a list of checked 1-D arrays, one per task."""
    tasks = [_float_1d(task, f"scores[{i}]") for i, task in enumerate(scores)]
    if not tasks:
        raise ValueError("scores holds no tasks")
    return tasks


def _check_reps(reps: int) -> None:
    if isinstance(reps, bool) or not isinstance(reps, int | np.integer) or reps < 1:
        raise ValueError(f"reps must be an integer >= 1, got {reps!r}")


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def _percentile_bounds(replicates: np.ndarray, confidence: float) -> np.ndarray:
    """The (1 - c) / 2 and (1 + c) / 2 quantiles of ``replicates`` along axis 0."""
    levels = [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0]
    return np.quantile(replicates, levels, axis=0)


def _iqm_rows(matrix: np.ndarray) -> np.ndarray:
    """The interquartile mean of each row: drop ``int(0.25 * n)`` from each end."""
    n = matrix.shape[1]
    cut = int(0.25 * n)
    return np.sort(matrix, axis=1)[:, cut : n - cut].mean(axis=1)


def iqm(values: ArrayLike) -> float:
    """Interquartile mean of all values: the mean after dropping ``int(0.25 * n)`` per end.

    Args:
        values: Scores, any shape (flattened), finite.

    Raises:
        ValueError: If ``values`` is empty or holds NaN or inf.
    """
    return float(_iqm_rows(_flat(values)[None, :])[0])


def mean(values: ArrayLike) -> float:
    """Mean of all values (flattened).

    Args:
        values: Scores, any shape, finite.

    Raises:
        ValueError: If ``values`` is empty or holds NaN or inf.
    """
    return float(_flat(values).mean())


def median(values: ArrayLike) -> float:
    """Median of all values (flattened).

    Args:
        values: Scores, any shape, finite.

    Raises:
        ValueError: If ``values`` is empty or holds NaN or inf.
    """
    return float(np.median(_flat(values)))


STATISTICS: dict[str, Statistic] = {"iqm": iqm, "mean": mean, "median": median}

_ROW_STATISTICS: dict[Statistic, Callable[[np.ndarray], np.ndarray]] = {
    iqm: _iqm_rows,
    mean: lambda matrix: matrix.mean(axis=1),
    median: lambda matrix: np.median(matrix, axis=1),
}


def _draw_indices(tasks: list[np.ndarray], reps: int, seed: int) -> list[np.ndarray]:
    """One ``[reps, runs]`` matrix of run indices per task, drawn in task order."""
    rng = np.random.default_rng(seed)
    return [rng.integers(0, task.size, size=(reps, task.size)) for task in tasks]


def _bootstrap(tasks: list[np.ndarray], statistic: Statistic, reps: int, seed: int) -> np.ndarray:
    draws = _draw_indices(tasks, reps, seed)
    matrix = np.concatenate([task[idx] for task, idx in zip(tasks, draws, strict=True)], axis=1)
    rows = _ROW_STATISTICS.get(statistic)
    if rows is not None:
        return np.asarray(rows(matrix), dtype=float)
    return np.array([float(statistic(row)) for row in matrix])


def stratified_bootstrap(
    scores: Scores, statistic: Statistic, *, reps: int = 2000, seed: int = 0
) -> np.ndarray:
    """``reps`` replicates of ``statistic`` over all tasks' scores, each task resampled alone.

    A replicate draws, for every task, as many runs as it has with replacement from its own
    runs, and applies ``statistic`` to the concatenation. Deterministic for a seed.

    Args:
        scores: One 1-D array of finite scores per task.
        statistic: A function of a 1-D array (``iqm``, ``mean``, ``median`` run vectorised).
        reps: Replicates (>= 1).
        seed: The generator's seed.

    Returns:
        ``[reps]`` float array.

    Raises:
        ValueError: If ``statistic`` is not callable, ``reps`` < 1, or a task's scores are empty,
            not 1-D, or not finite.
    """
    if not callable(statistic):
        raise ValueError(f"statistic must be callable, got {statistic!r}")
    _check_reps(reps)
    return _bootstrap(_task_scores(scores), statistic, reps, seed)


def interval_estimate(
    scores: Scores,
    statistic: Statistic,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """(point, lower, upper): ``statistic`` on the scores and its percentile bootstrap CI.

    Args:
        scores: One 1-D array of finite scores per task.
        statistic: A function of a 1-D array.
        reps: Bootstrap replicates (>= 1).
        confidence: The interval's level, in (0, 1).
        seed: The generator's seed.

    Returns:
        The point estimate and the interval's bounds.

    Raises:
        ValueError: If an argument is invalid (see ``stratified_bootstrap``) or ``confidence`` is
            outside (0, 1).
    """
    if not callable(statistic):
        raise ValueError(f"statistic must be callable, got {statistic!r}")
    _check_reps(reps)
    _check_confidence(confidence)
    tasks = _task_scores(scores)
    point = float(statistic(np.concatenate(tasks)))
    low, high = _percentile_bounds(_bootstrap(tasks, statistic, reps, seed), confidence)
    return point, float(low), float(high)


def _taus(taus: ArrayLike) -> np.ndarray:
    return _float_1d(np.atleast_1d(np.asarray(taus, dtype=float)), "taus", allow_inf=True)


def performance_profile(scores: Scores, taus: ArrayLike) -> np.ndarray:
    """For each tau, the fraction of runs scoring > tau, per task, averaged over tasks.

    Args:
        scores: One 1-D array of finite scores per task.
        taus: The thresholds (infinities allowed).

    Returns:
        ``[len(taus)]`` fractions.

    Raises:
        ValueError: If the scores or taus are empty, not 1-D, or hold NaN (scores: or inf).
    """
    tasks, thresholds = _task_scores(scores), _taus(taus)
    fractions = [np.mean(task[:, None] > thresholds[None, :], axis=0) for task in tasks]
    return np.mean(fractions, axis=0)


def _run_counts(idx: np.ndarray, runs: int) -> np.ndarray:
    """How often each run is drawn in each row of an index matrix ``[reps, runs]``."""
    offsets = idx + runs * np.arange(idx.shape[0])[:, None]
    return np.bincount(offsets.ravel(), minlength=idx.size).reshape(idx.shape)


def performance_profile_ci(
    scores: Scores,
    taus: ArrayLike,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(profile, lower, upper) per tau, by the stratified bootstrap of ``stratified_bootstrap``.

    The resamples are the same ones ``stratified_bootstrap`` draws for the same scores and seed.

    Args:
        scores: One 1-D array of finite scores per task.
        taus: The thresholds.
        reps: Bootstrap replicates (>= 1).
        confidence: The band's level, in (0, 1).
        seed: The generator's seed.

    Returns:
        The profile and its lower and upper bounds, each ``[len(taus)]``.

    Raises:
        ValueError: If an argument is invalid.
    """
    _check_reps(reps)
    _check_confidence(confidence)
    tasks, thresholds = _task_scores(scores), _taus(taus)
    replicates = np.zeros((reps, thresholds.size))
    for task, idx in zip(tasks, _draw_indices(tasks, reps, seed), strict=True):
        above = (task[:, None] > thresholds[None, :]).astype(float)
        replicates += _run_counts(idx, task.size) @ above / task.size
    low, high = _percentile_bounds(replicates / len(tasks), confidence)
    return performance_profile(tasks, thresholds), low, high


def _curve(steps: ArrayLike, values: ArrayLike, *, strict: bool) -> tuple[np.ndarray, np.ndarray]:
    """One run's curve checked: same lengths, steps non-decreasing (increasing if strict)."""
    steps, values = _float_1d(steps, "steps"), _float_1d(values, "values")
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
    points = _float_1d(grid, "grid", allow_inf=True)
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
    low, high = _percentile_bounds(means, confidence)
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
    _check_reps(reps)
    _check_confidence(confidence)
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
