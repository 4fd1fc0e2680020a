"""The thesis experiments' bookkeeping: when a run counts as solved, what is measured after."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dqnlib.config import Config
from dqnlib.experiments import load_spec
from dqnlib.experiments.runner import prepare, run_dir_of
from examples.thesis.common import (
    EXPERIMENT_FILE,
    FIGURES,
    SOLVE_STREAK,
    plot_conditions,
    solve_index,
    summarise_run,
)
from examples.thesis.report import main as report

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
    row = summarise_run(episodes, {"steps": 1000, "train_seconds": 2.0})
    assert row["solve_episode"] == 5 and row["solve_step"] == 2510
    # after episode 5: 250, 500, (random 12 left out), 500
    assert row["episodes_after_solve"] == 3
    assert row["max_score_fraction_after_solve"] == pytest.approx(2 / 3)
    assert row["mean_length_after_solve"] == pytest.approx(1250 / 3)
    assert row["min_length_after_solve"] == 250
    assert row["us_per_step"] == pytest.approx(2000.0)


def test_the_experiment_file_holds_every_condition_the_figures_show():
    spec = load_spec(EXPERIMENT_FILE)
    names = {c.name for c in spec.conditions}
    assert {name for figure in FIGURES for name, _ in figure.conditions} == names
    assert spec.steps == 30_000 and spec.seeds == tuple(range(10))
    configs = {r.condition.name: r.config() for r in spec.runs() if r.seed == 0}
    assert all(c.eval.every_steps == 0 for c in configs.values())
    frozen = configs["ddqn-frozen"].early_stop
    assert (frozen.threshold, frozen.times_in_a_row, frozen.source, frozen.action) == (
        500,
        SOLVE_STREAK,
        "train",
        "freeze",
    )
    assert configs["uniform"].early_stop.threshold is None
    assert configs["random-every-25"].exploration.random_episode_every == 25
    assert configs["prioritized"].replay.sampler.name == "prioritized"
    assert [p.name for p in configs["failure-partition-per"].replay.partitions] == ["failure"]
    assert configs["dqn-frozen"].agent.rule.args["target"] == "dqn"


def test_the_report_reads_finished_runs_of_the_experiment_directory(tmp_path):
    spec = load_spec(EXPERIMENT_FILE)
    exp = tmp_path / "exp"
    prepare(spec, exp)
    lengths = [20, 500, 500, 500, 500, 500, 480, 500]
    for run in spec.runs()[:8]:  # seed 0 of every condition; the others not finished
        run_dir = run_dir_of(exp, run)
        run_dir.mkdir(parents=True)
        (run_dir / "config.json").write_text(Config().to_json())
        pd.DataFrame({"episode": range(8), "step": np.cumsum(lengths),
                      "episode_return": lengths, "length": lengths, "random": False,
                      "epsilon": 0.02, "wall_time": np.arange(1, 9)}).to_csv(
            run_dir / "episodes.csv", index=False)  # fmt: skip
        (run_dir / "done.json").write_text("{}")
    report([str(exp), "--out", str(tmp_path / "out")])
    summary = pd.read_csv(tmp_path / "out" / "partitioned_memory_summary.csv")
    assert summary["condition"].tolist() == [
        "uniform",
        "prioritized",
        "failure partition",
        "failure partition + prioritized",
    ]
    assert (summary["seeds"] == 1).all() and (summary["median steps to solve"] == 2520).all()
    iqm = pd.read_csv(tmp_path / "out" / "partitioned_memory_iqm_summary.csv")
    # the last 20 (here: all 8) training episodes: mean 437.5
    assert iqm["final return iqm"].str.startswith("437.5 [437.5, 437.5]").all()
    assert (tmp_path / "out" / "fig5_exploration.png").is_file()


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
