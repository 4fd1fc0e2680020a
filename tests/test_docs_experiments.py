"""The thesis experiments' bookkeeping: when a run counts as solved, what is measured after."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from examples.thesis.common import (
    SOLVE_STREAK,
    Condition,
    plot_conditions,
    run_dir_of,
    solve_index,
    summarise_run,
)

ALL = np.ones(12, dtype=bool)


def test_solve_streak_is_five_maximal_episodes_in_a_row():
    assert SOLVE_STREAK == 5
    lengths = np.array([500, 500, 500, 500, 20, 500, 500, 500, 500, 500, 30, 500])
    assert solve_index(lengths, ALL) == 9  # the first streak broke at index 4
    assert solve_index(lengths[:9], ALL[:9]) is None


def test_random_episodes_neither_count_nor_break_the_streak():
    lengths = np.array([500, 500, 15, 500, 500, 500, 20, 20, 20, 20, 20, 20])
    learning = np.array([True, True, False, True, True, True] + [True] * 6)
    assert solve_index(lengths, learning) == 5
    assert solve_index(lengths, np.ones(12, dtype=bool)) is None


def test_summary_measures_after_the_solving_episode_only():
    lengths = [10, 500, 500, 500, 500, 500, 250, 500, 12, 500]
    episodes = pd.DataFrame(
        {
            "length": lengths,
            "step": np.cumsum(lengths),
            "random": [False] * 8 + [True, False],
        }
    )
    done = {"steps": 1000, "updates": 500, "train_seconds": 2.0}
    row = summarise_run(episodes, done)
    assert row["solve_episode"] == 5 and row["solve_step"] == 2510
    # after episode 5: 250, 500, (random 12 left out), 500
    assert row["episodes_after_solve"] == 3
    assert row["max_score_fraction_after_solve"] == pytest.approx(2 / 3)
    assert row["mean_length_after_solve"] == pytest.approx(1250 / 3)
    assert row["min_length_after_solve"] == 250
    assert row["us_per_step"] == pytest.approx(2000.0)


def test_run_directory_names_follow_the_whole_config():
    plain, _ = run_dir_of(Condition("a", "ddqn"), seed=0, steps=1000)
    renamed, _ = run_dir_of(Condition("b", "ddqn"), seed=0, steps=1000)
    changed, config = run_dir_of(Condition("a", "ddqn", ("agent.lr=5e-4",)), seed=0, steps=1000)
    assert plain == renamed  # the display name does not matter, so conditions share runs
    assert changed != plain and config.agent.lr == 5e-4
    assert run_dir_of(Condition("a", "ddqn"), seed=1, steps=1000)[0] != plain


def test_plot_writes_a_figure(tmp_path):
    frame = pd.DataFrame(
        {
            "condition": ["x"] * 6 + ["y"] * 6,
            "seed": [0, 0, 0, 1, 1, 1] * 2,
            "length": [10, 20, 30, 40, 50, 60] * 2,
            "random": [False, True, False] * 4,
        }
    )
    out = plot_conditions(frame, tmp_path / "fig.png", title="t", window=2)
    assert out.stat().st_size > 1000
