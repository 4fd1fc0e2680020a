"""dqnlib.experiments.stats: rliable's aggregate statistics and the learning-curve helpers."""

from __future__ import annotations

import itertools
import warnings
from collections import Counter

import numpy as np
import pytest

from dqnlib.experiments.stats import (
    STATISTICS,
    band,
    interval_estimate,
    iqm,
    mean,
    median,
    normalised_area,
    performance_profile,
    performance_profile_ci,
    steps_to_threshold,
    stratified_bootstrap,
    to_grid,
)

# --- point statistics --------------------------------------------------------------------------


def test_iqm_of_eight_values_is_the_mean_of_the_middle_four():
    assert iqm([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)


def test_iqm_of_ten_values_drops_two_from_each_end():
    values = [100.0, -50.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 90.0, -40.0]
    assert iqm(values) == pytest.approx(np.mean([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))


def test_iqm_of_three_values_drops_nothing():
    assert iqm([1.0, 2.0, 10.0]) == pytest.approx(13.0 / 3.0)


def test_iqm_flattens_a_matrix():
    assert iqm([[1, 2, 3, 4], [5, 6, 7, 8]]) == pytest.approx(4.5)


def test_iqm_matches_scipy_trim_mean():
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(7)
    for n in range(1, 30):
        values = rng.normal(size=n)
        assert iqm(values) == pytest.approx(stats.trim_mean(values, 0.25, axis=None))


def test_mean_and_median_flatten():
    assert mean([[1.0, 2.0], [3.0, 10.0]]) == pytest.approx(4.0)
    assert median([[1.0, 2.0], [3.0, 10.0]]) == pytest.approx(2.5)


def test_statistics_names_the_three_functions():
    assert {"iqm": iqm, "mean": mean, "median": median} == STATISTICS


# --- stratified bootstrap and interval estimates -----------------------------------------------

SCORES = [np.array([0.1, 0.5, 0.9, 0.3, 0.7]), np.array([2.0, 1.0, 4.0]), np.array([1.5, 0.0])]


def test_bootstrap_is_deterministic_for_a_seed_and_changes_with_it():
    first = stratified_bootstrap(SCORES, iqm, reps=300, seed=5)
    assert first.shape == (300,)
    np.testing.assert_array_equal(first, stratified_bootstrap(SCORES, iqm, reps=300, seed=5))
    assert not np.array_equal(first, stratified_bootstrap(SCORES, iqm, reps=300, seed=6))


@pytest.mark.parametrize("name", ["iqm", "mean", "median"])
def test_vectorised_statistics_match_applying_them_row_by_row(name):
    statistic = STATISTICS[name]
    fast = stratified_bootstrap(SCORES, statistic, reps=400, seed=1)
    slow = stratified_bootstrap(SCORES, lambda x: statistic(x), reps=400, seed=1)
    np.testing.assert_allclose(fast, slow)


def test_bootstrap_matches_the_exact_stratified_distribution():
    # Task A = [0, 1], task B = [0, 3]: enumerate every resample of each task on its own.
    tasks = [np.array([0.0, 1.0]), np.array([0.0, 3.0])]
    exact: Counter[float] = Counter()
    for a in itertools.product(tasks[0], repeat=2):
        for b in itertools.product(tasks[1], repeat=2):
            exact[float(np.mean(a + b))] += 1
    replicates = stratified_bootstrap(tasks, mean, reps=20_000, seed=0)
    seen = Counter(float(v) for v in replicates)
    # Pooling the tasks would reach e.g. mean(3, 3, 3, 3) = 3; stratified resampling cannot.
    assert set(seen) <= set(exact)
    for value, count in exact.items():
        assert seen[value] / replicates.size == pytest.approx(count / 16, abs=0.015)


def test_a_constant_task_adds_no_variance():
    varied, constant = np.array([1.0, 2.0, 4.0]), np.full(4, 5.0)
    both = stratified_bootstrap([varied, constant], mean, reps=500, seed=3)
    alone = stratified_bootstrap([varied], lambda x: (x.sum() + 20.0) / 7.0, reps=500, seed=3)
    np.testing.assert_allclose(both, alone)
    assert both.std() > 0


def test_interval_estimate_point_is_the_statistic_and_inside_the_interval():
    point, low, high = interval_estimate(SCORES, iqm, reps=500, seed=2)
    assert point == pytest.approx(iqm(np.concatenate(SCORES)))
    assert low <= point <= high
    assert low < high


def test_interval_estimate_uses_the_percentiles_of_the_replicates():
    replicates = stratified_bootstrap(SCORES, mean, reps=500, seed=4)
    _, low, high = interval_estimate(SCORES, mean, reps=500, confidence=0.9, seed=4)
    assert low == pytest.approx(np.quantile(replicates, 0.05))
    assert high == pytest.approx(np.quantile(replicates, 0.95))


def test_interval_estimate_is_deterministic_for_a_seed():
    first = interval_estimate(SCORES, median, reps=300, seed=9)
    assert first == interval_estimate(SCORES, median, reps=300, seed=9)
    assert first != interval_estimate(SCORES, median, reps=300, seed=10)


def test_one_run_per_task_collapses_the_interval():
    scores = [np.array([1.0]), np.array([4.0]), np.array([2.5])]
    replicates = stratified_bootstrap(scores, iqm, reps=200, seed=0)
    np.testing.assert_array_equal(replicates, np.full(200, iqm([1.0, 4.0, 2.5])))
    point, low, high = interval_estimate(scores, iqm, reps=200, seed=0)
    assert low == point == high


def test_wider_confidence_gives_a_wider_interval():
    _, low_90, high_90 = interval_estimate(SCORES, mean, reps=1000, confidence=0.9, seed=0)
    _, low_99, high_99 = interval_estimate(SCORES, mean, reps=1000, confidence=0.99, seed=0)
    assert low_99 <= low_90 < high_90 <= high_99


# --- performance profiles ----------------------------------------------------------------------


def test_performance_profile_averages_tasks_with_different_run_counts():
    scores = [np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.0, 10.0])]
    # tau 0: (4/4 + 1/2) / 2; tau 1.5: (3/4 + 1/2) / 2; tau 5: (0/4 + 1/2) / 2 (strictly >).
    profile = performance_profile(scores, [0.0, 1.5, 5.0])
    np.testing.assert_allclose(profile, [0.75, 0.625, 0.25])


def test_performance_profile_counts_strictly_above_tau():
    np.testing.assert_allclose(performance_profile([np.array([1.0, 2.0])], [1.0, 2.0]), [0.5, 0])


def test_performance_profile_ci_matches_the_bootstrap_of_the_fraction_above():
    # With equal run counts the profile is the fraction of all runs above tau: the same
    # resamples give the same interval as interval_estimate on that statistic.
    scores = [np.array([0.2, 0.6, 0.9]), np.array([0.1, 0.4, 0.8]), np.array([0.5, 0.7, 0.3])]
    taus = np.array([0.25, 0.5, 0.75])
    profile, low, high = performance_profile_ci(scores, taus, reps=400, seed=8)
    np.testing.assert_allclose(profile, performance_profile(scores, taus))
    for i, tau in enumerate(taus):
        _, want_low, want_high = interval_estimate(
            scores, lambda x, tau=tau: float(np.mean(x > tau)), reps=400, seed=8
        )
        assert low[i] == pytest.approx(want_low)
        assert high[i] == pytest.approx(want_high)
    assert np.all(low <= profile) and np.all(profile <= high)


def test_performance_profile_ci_collapses_with_one_run_per_task():
    scores = [np.array([1.0]), np.array([3.0])]
    profile, low, high = performance_profile_ci(scores, [0.0, 2.0, 4.0], reps=100)
    np.testing.assert_allclose(profile, [1.0, 0.5, 0.0])
    np.testing.assert_array_equal(low, profile)
    np.testing.assert_array_equal(high, profile)


# --- learning curves ---------------------------------------------------------------------------


def test_steps_to_threshold_returns_the_first_step_reaching_it():
    steps, values = [0, 10, 20, 30], [0.0, 0.5, 0.9, 1.0]
    assert steps_to_threshold(steps, values, 0.9, budget=100) == (20.0, True)
    assert steps_to_threshold(steps, values, 0.7, budget=100) == (20.0, True)
    assert steps_to_threshold(steps, values, 0.0, budget=100) == (0.0, True)


def test_steps_to_threshold_is_censored_at_the_budget_when_never_reached():
    assert steps_to_threshold([0, 10, 20], [0.0, 0.5, 0.9], 2.0, budget=50) == (50.0, False)


def test_steps_to_threshold_ignores_steps_past_the_budget():
    assert steps_to_threshold([0, 10, 30], [0.0, 0.5, 1.0], 1.0, budget=25) == (25.0, False)


def test_normalised_area_of_a_trapezoid():
    # Area 0..10 is 50 (a triangle), 10..30 is 200 (a rectangle); span 30.
    assert normalised_area([0, 10, 30], [0, 10, 10]) == pytest.approx(250.0 / 30.0)


def test_normalised_area_of_a_single_point_is_its_value():
    assert normalised_area([7], [3.5]) == 3.5


def test_to_grid_interpolates_inside_and_gives_nan_outside():
    got = to_grid([0, 10, 20], [0.0, 10.0, 0.0], [-5, 0, 5, 15, 20, 25])
    np.testing.assert_allclose(got, [np.nan, 0.0, 5.0, 5.0, 0.0, np.nan])


# --- bands -------------------------------------------------------------------------------------

CURVES = np.array(
    [
        [1.0, 2.0, np.nan],
        [3.0, np.nan, np.nan],
        [5.0, 6.0, np.nan],
        [7.0, 8.0, np.nan],
    ]
)


def _band_quietly(curves, kind, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return band(curves, kind, **kwargs)


def test_iqr_band_is_median_and_quartiles_ignoring_nan():
    centre, low, high = _band_quietly(CURVES, "iqr")
    np.testing.assert_allclose(centre, [4.0, 6.0, np.nan])
    np.testing.assert_allclose(low, [2.5, 4.0, np.nan])
    np.testing.assert_allclose(high, [5.5, 7.0, np.nan])


def test_minmax_band_is_mean_min_and_max_ignoring_nan():
    centre, low, high = _band_quietly(CURVES, "minmax")
    np.testing.assert_allclose(centre, [4.0, 16.0 / 3.0, np.nan])
    np.testing.assert_allclose(low, [1.0, 2.0, np.nan])
    np.testing.assert_allclose(high, [7.0, 8.0, np.nan])


def test_ci_band_of_two_runs_spans_their_values():
    # Resamples of (0, 1) have means 0, 0.5, 1 with chances 1/4, 1/2, 1/4.
    centre, low, high = band(np.array([[0.0], [1.0]]), "ci", reps=1000, seed=0)
    np.testing.assert_allclose([centre[0], low[0], high[0]], [0.5, 0.0, 1.0])


def test_ci_band_ignores_nan_and_collapses_on_one_run():
    curves = np.array([[np.nan, 4.0, np.nan], [10.0, np.nan, np.nan], [20.0, np.nan, np.nan]])
    centre, low, high = _band_quietly(curves, "ci", reps=500, seed=1)
    np.testing.assert_allclose(centre, [15.0, 4.0, np.nan])
    assert 10.0 <= low[0] < 15.0 < high[0] <= 20.0
    assert low[1] == high[1] == 4.0
    assert np.isnan(low[2]) and np.isnan(high[2])


def test_ci_band_resamples_whole_curves_when_none_is_missing():
    base = np.array([0.3, 1.2, 2.0, 0.1, 0.9])
    curves = np.stack([base, base + 5.0, 2.0 * base], axis=1)
    centre, low, high = band(curves, "ci", reps=800, seed=2)
    assert np.all(low < centre) and np.all(centre < high)
    assert low[1] == pytest.approx(low[0] + 5.0)
    assert high[2] == pytest.approx(2.0 * high[0])


def test_ci_band_is_deterministic_for_a_seed():
    curves = np.random.default_rng(0).normal(size=(6, 4))
    first = band(curves, "ci", reps=200, seed=3)
    second = band(curves, "ci", reps=200, seed=3)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: iqm([]), "values is empty"),
        (lambda: mean([1.0, np.nan]), "values holds NaN"),
        (lambda: median([1.0, np.inf]), "values holds inf"),
        (lambda: stratified_bootstrap([], mean), "scores holds no tasks"),
        (lambda: stratified_bootstrap([[1.0], []], mean), r"scores\[1\] is empty"),
        (lambda: stratified_bootstrap([[1.0, np.nan]], mean), r"scores\[0\] holds NaN"),
        (lambda: stratified_bootstrap([[[1.0, 2.0]]], mean), r"scores\[0\] must be 1-D"),
        (lambda: stratified_bootstrap([[1.0]], mean, reps=0), "reps must be"),
        (lambda: stratified_bootstrap([[1.0]], mean, reps=2.5), "reps must be"),
        (lambda: stratified_bootstrap([[1.0]], "mean"), "statistic must be callable"),
        (lambda: interval_estimate([[1.0]], mean, confidence=0.0), "confidence"),
        (lambda: interval_estimate([[1.0]], mean, confidence=1.0), "confidence"),
        (lambda: interval_estimate([[1.0]], mean, confidence=1.5), "confidence"),
        (lambda: performance_profile([[1.0]], [np.nan]), "taus holds NaN"),
        (lambda: performance_profile_ci([[1.0]], [0.0], reps=0), "reps must be"),
        (lambda: steps_to_threshold([0, 2, 1], [0, 0, 0], 1.0, 5), "non-decreasing"),
        (lambda: steps_to_threshold([0, 1], [0.0], 1.0, 5), "differ in length"),
        (lambda: steps_to_threshold([0, 1], [0, 1], np.nan, 5), "threshold is NaN"),
        (lambda: steps_to_threshold([0, 1], [0, 1], 1.0, -1), "budget must be"),
        (lambda: normalised_area([], []), "steps is empty"),
        (lambda: normalised_area([3, 3], [1.0, 2.0]), "steps span nothing"),
        (lambda: to_grid([0, 1, 1], [0, 1, 2], [0.5]), "strictly increasing"),
        (lambda: to_grid([0, 1], [0, 1], [np.nan]), "grid holds NaN"),
        (lambda: band(np.ones(3), "iqr"), "curves must be"),
        (lambda: band(np.ones((0, 3)), "iqr"), "curves must be"),
        (lambda: band(np.ones((2, 3)), "ci", reps=0), "reps must be"),
        (lambda: band(np.ones((2, 3)), "ci", confidence=2.0), "confidence"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_unknown_band_kind_lists_the_three_kinds():
    with pytest.raises(ValueError, match="'iqr', 'minmax', 'ci'"):
        band(np.ones((2, 3)), "std")
