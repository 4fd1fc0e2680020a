"""Figures that tell the truth: a run's last evaluation is carried to its end (marked), so a
condition's curve does not drop where solved runs stopped being evaluated; few runs are
said to be few; the run plot is by env step unless asked."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dqnlib.experiments.compare import RunData, curve_table, summary_table
from dqnlib.visual.plots import plot_runs


def _run(seed: int, eval_steps: list[int], value: float, end: int = 6_000) -> RunData:
    steps = np.arange(100, end + 1, 100)
    episodes = pd.DataFrame(
        {
            "episode": np.arange(len(steps)),
            "step": steps,
            "episode_return": np.full(len(steps), value),
        }
    )
    evals = pd.DataFrame({"step": eval_steps, "mean_return": np.full(len(eval_steps), value)})
    return RunData("CartPole-v1", "A", seed, end, episodes, evals)


def test_a_frozen_runs_last_evaluation_is_carried_to_its_end():
    # seed 0 solved and was last evaluated at 2,000 (a frozen policy, 0.2's back-off); seed 1
    # was evaluated to the end at 100
    runs = [_run(0, [1_000, 2_000], 500.0), _run(1, list(range(1_000, 6_001, 1_000)), 100.0)]
    table = curve_table(runs, band="minmax", points=6)
    late = table[(table["curve"] == "eval") & (table["x"] == 5_000)].iloc[0]
    assert late["runs"] == 2 and late["carried"] == 1  # both count; one is carried
    assert late["centre"] == 300.0 and (late["low"], late["high"]) == (100.0, 500.0)
    early = table[(table["curve"] == "eval") & (table["x"] == 2_000)].iloc[0]
    assert early["carried"] == 0


def test_a_condition_of_few_runs_says_so():
    few = summary_table([_run(s, [6_000], 100.0) for s in range(3)], reps=50)
    assert few["note"].iloc[0] == "n=3 < 10: IQM and intervals rest on few runs"
    many = summary_table([_run(s, [6_000], 100.0) for s in range(10)], reps=50)
    assert "note" not in many or many["note"].isna().all()


def test_the_run_plot_is_by_env_step_unless_asked(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    pd.DataFrame({"episode": [0, 1, 2], "step": [10, 30, 60], "episode_return": [1.0, 2.0, 3.0],
                  "length": [10, 20, 30]}).to_csv(run / "episodes.csv", index=False)  # fmt: skip
    for by in ("step", "episode"):
        assert plot_runs([run], tmp_path / f"by-{by}", by=by).is_file()
    with pytest.raises(ValueError, match="by must be"):
        plot_runs([run], tmp_path / "x", by="seconds")
