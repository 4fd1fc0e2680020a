"""Aggregate statistics for comparing RL runs, as rliable defines them (Agarwal et al. 2021).

Scores are per task: a sequence of 1-D arrays, one per task (environment), each holding one
score per run (seed); tasks may hold different numbers of runs. Interval estimates come from a
stratified percentile bootstrap: each task's runs are resampled with replacement on their own,
so the set of tasks stays fixed and only run-to-run variation enters the interval. The
learning-curve helpers (``steps_to_threshold``, ``normalised_area``, ``to_grid``, ``band``)
live in ``dqnlib.experiments.curves``; they import from here as well.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike

from dqnlib.experiments._common import check_confidence, check_reps, float_1d, percentile_bounds
from dqnlib.experiments.curves import (  # noqa: F401  (re-exported)
    BAND_KINDS,
    band,
    normalised_area,
    steps_to_threshold,
    to_grid,
)

Scores: TypeAlias = Sequence[ArrayLike]
Statistic: TypeAlias = Callable[[np.ndarray], float]


def _flat(values: ArrayLike) -> np.ndarray:
    """All of ``values`` flattened, checked like a score array."""
    return float_1d(np.asarray(values, dtype=float).ravel(), "values")


def _task_scores(scores: Scores) -> list[np.ndarray]:
    """``scores`` as a list of checked 1-D arrays, one per task."""
    tasks = [float_1d(task, f"scores[{i}]") for i, task in enumerate(scores)]
    if not tasks:
        raise ValueError("scores holds no tasks")
    return tasks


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
    check_reps(reps)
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
    check_reps(reps)
    check_confidence(confidence)
    tasks = _task_scores(scores)
    point = float(statistic(np.concatenate(tasks)))
    low, high = percentile_bounds(_bootstrap(tasks, statistic, reps, seed), confidence)
    return point, float(low), float(high)


def _taus(taus: ArrayLike) -> np.ndarray:
    return float_1d(np.atleast_1d(np.asarray(taus, dtype=float)), "taus", allow_inf=True)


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
    check_reps(reps)
    check_confidence(confidence)
    tasks, thresholds = _task_scores(scores), _taus(taus)
    replicates = np.zeros((reps, thresholds.size))
    for task, idx in zip(tasks, _draw_indices(tasks, reps, seed), strict=True):
        above = (task[:, None] > thresholds[None, :]).astype(float)
        replicates += _run_counts(idx, task.size) @ above / task.size
    low, high = percentile_bounds(replicates / len(tasks), confidence)
    return performance_profile(tasks, thresholds), low, high
