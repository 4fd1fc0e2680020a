"""benchmarks.minatar_clock: the verdicts, the curve windows, resuming and the table."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from benchmarks.minatar_clock import FIELDS, append, curve, done_runs
from benchmarks.minatar_clock_report import ANCHORS, table, verdict


@pytest.mark.parametrize(
    ("game", "scores", "minutes", "expected"),
    [
        ("Asterix", [17.0, 18.0, 16.0], [4.0, 5.0, 3.0], ("yes", "-")),  # mean 17, slowest 5
        ("Asterix", [17.0, 18.0, 15.9], [4.0, 4.0, 4.0], ("no", "-")),  # mean below 17
        ("Asterix", [30.0, 30.0, 30.0], [4.0, 5.1, 4.0], ("no", "-")),  # one run past 5 min
        ("Breakout", [20.0, 20.0, 20.0], [4.0, 4.0, 4.0], ("yes", "yes")),
        ("Breakout", [19.0, 20.0, 20.0], [4.0, 4.0, 4.0], ("yes", "no")),  # 2x not reached
        ("SpaceInvaders", [90.0, 90.0, 90.0], [6.0, 6.0, 6.0], ("no", "yes")),  # 2x in 15 min
    ],
)
def test_verdicts(game: str, scores: list, minutes: list, expected: tuple[str, str]) -> None:
    assert verdict(game, pd.Series(scores), pd.Series(minutes)) == expected


def test_curve_averages_the_episodes_ending_in_each_window(tmp_path: Path) -> None:
    steps = [10, 25, 26, 50, 100, 2000, 4000]  # budget 4000: windows of 100 steps
    scores = [1.0, 3.0, 5.0, 7.0, 9.0, 2.0, 4.0]
    pd.DataFrame(
        {"step": steps, "score": scores, "wall_time": [float(s) / 10 for s in steps]}
    ).to_csv(tmp_path / "episodes.csv", index=False)
    points = curve(tmp_path, 4000)
    assert points["step"].tolist() == [100.0, 2000.0, 4000.0]  # window ends, empty ones left out
    assert points["score"].tolist() == [5.0, 2.0, 4.0]  # (1 + 3 + 5 + 7 + 9) / 5
    assert points["wall_seconds"].tolist() == [10.0, 200.0, 400.0]


def test_curve_of_a_run_on_the_game_reward_reads_the_return(tmp_path: Path) -> None:
    pd.DataFrame({"step": [40], "episode_return": [6.0], "wall_time": [1.0]}).to_csv(
        tmp_path / "episodes.csv", index=False
    )
    assert curve(tmp_path, 40)["score"].tolist() == [6.0]


def test_finished_runs_are_skipped_on_a_rerun(tmp_path: Path) -> None:
    raw = tmp_path / "raw.csv"
    assert done_runs(raw) == set()
    for seed in (0, 1):
        row = {"game": "Breakout", "preset": "pqn", "seed": seed, "score": 1.0}
        append(raw, pd.DataFrame([row]), FIELDS)
    assert done_runs(raw) == {("Breakout", "pqn", 0), ("Breakout", "pqn", 1)}
    assert list(pd.read_csv(raw).columns) == list(FIELDS)  # one header


def test_table_row_states_budget_minutes_scores_and_ratio() -> None:
    raw = pd.DataFrame(
        {
            "game": ["Freeway"] * 2,
            "preset": ["pqn"] * 2,
            "seed": [1, 0],
            "env_steps": [1_200_000] * 2,
            "seconds": [240.0, 180.0],
            "score": [60.0, 40.0],
            "returncode": [0, 0],
        }
    )
    row = table(raw)[2]
    assert row.startswith("| MinAtar/Freeway-v1 | `pqn` | 1,200,000 | 2 | 3.5; 4.0 | 40.0, 60.0 |")
    assert f"| 50.0 | {ANCHORS['Freeway']:g} | 1.00 | yes | - |" in row
