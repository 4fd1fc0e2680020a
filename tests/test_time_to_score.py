"""The time-to-score harness: its protocol's schedule, the driver's timing and censoring of a
run, the resumable raw file and the table's medians (censored runs count as never)."""

from __future__ import annotations

import math
import stat
from pathlib import Path

import pytest

from benchmarks import score_protocol, time_to_score
from benchmarks.peer_settings import tianshou_epsilon
from benchmarks.score_protocol import ScoreWatch, Task


def test_tianshou_epsilon_schedules_match_their_examples_by_hand():
    assert tianshou_epsilon(("constant", 0.1), 10**6) == 0.1
    assert tianshou_epsilon(("exponential", 0.73, 0.01), 0) == 0.73
    assert tianshou_epsilon(("exponential", 0.73, 0.01), 100_000) == pytest.approx(
        0.73 * (1 - 5e-6) ** 100_000
    )
    assert tianshou_epsilon(("exponential", 0.73, 0.01), 10**7) == 0.01  # floored
    assert tianshou_epsilon(("acrobot", 0.5), 100_000) == 0.5
    assert tianshou_epsilon(("acrobot", 0.5), 300_000) == pytest.approx(0.5 - 0.5 * 0.25)
    assert tianshou_epsilon(("acrobot", 0.5), 900_000) == 0.25
    with pytest.raises(ValueError, match="unknown"):
        tianshou_epsilon(("cosine", 1.0), 0)


def test_the_watch_evaluates_once_per_interval_and_hits_only_when_confirmed(monkeypatch, capsys):
    asked: list[tuple[int, int]] = []
    means = iter([10.0, 200.0, 150.0, 210.0, 205.0])  # eval, eval+confirm(fails), eval+confirm

    def fake_mean(act, env_id, episodes, seed):
        asked.append((episodes, seed))
        return next(means)

    monkeypatch.setattr(score_protocol, "greedy_mean", fake_mean)
    watch = ScoreWatch(Task("X-v0", 200.0, 1_000), act=lambda obs: obs)
    assert [watch.maybe_evaluate(s) for s in (999, 1_000, 1_500, 2_000)] == [False] * 4
    assert watch.maybe_evaluate(3_700) is True  # one evaluation for the crossing, then a hit
    assert watch.maybe_evaluate(4_000) is True  # and no more evaluations
    assert [e for e, _ in asked] == [10, 10, 100, 10, 100]
    assert watch.next_step == 4_000
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 3 and '"hit": true' in lines[-1] and '"hit"' not in lines[1]


def _fake_python(tmp_path: Path, body: str) -> str:
    script = tmp_path / "fake-python"
    script.write_text("#!/bin/sh\n" + body + "\n")
    script.chmod(script.stat().st_mode | stat.S_IEXEC)
    return str(script)


def test_a_run_is_timed_to_its_hit_and_censored_at_the_limit_or_its_budget(tmp_path):
    hit = _fake_python(
        tmp_path,
        """echo '{"event": "eval", "step": 1000, "mean": 480.0, "confirm": 490.0, "hit": true}'
sleep 30""",
    )
    row = time_to_score.run_once(hit, "dqnlib:x", "CartPole-v1", 0, limit=20.0)
    assert row["outcome"] == "hit" and row["seconds"] < 10 and row["env_steps"] == 1000
    assert row["best_mean"] == 480.0 and row["threads"] == 1

    slow = _fake_python(tmp_path, """echo '{"event": "eval", "step": 5, "mean": 1.0}'; sleep 30""")
    row = time_to_score.run_once(slow, "sb3-dqn", "CartPole-v1", 0, limit=1.0)
    assert row["outcome"] == "censored" and math.isinf(row["seconds"]) and "1 s" in row["note"]

    ended = _fake_python(tmp_path, """echo '{"event": "end", "step": 50000}'""")
    row = time_to_score.run_once(ended, "sb3-dqn", "CartPole-v1", 0, limit=20.0)
    assert row["outcome"] == "censored" and "budget ended at 50000" in row["note"]

    broken = _fake_python(
        tmp_path, "echo 'Traceback...' >&2; echo 'ImportError: no sb3' >&2; exit 1"
    )
    row = time_to_score.run_once(broken, "sb3-dqn", "CartPole-v1", 0, limit=20.0)
    assert row["outcome"] == "error" and "ImportError: no sb3" in row["note"]


def test_the_table_counts_censored_runs_as_never_and_compares_with_the_best_peer(tmp_path):
    raw = tmp_path / "raw.csv"
    runs = [("dqnlib:p", [10.0, 12.0, math.inf]), ("sb3-dqn", [40.0, 50.0, 60.0]),
            ("tianshou-dqn", [math.inf, math.inf, 5.0])]  # fmt: skip
    for name, seconds in runs:
        for seed, value in enumerate(seconds):
            outcome = "hit" if math.isfinite(value) else "censored"
            row = dict.fromkeys(time_to_score.FIELDS, "") | {
                "env": "CartPole-v1", "contender": name, "seed": seed, "outcome": outcome,
                "seconds": value, "note": "" if outcome == "hit" else "no hit in 600 s",
                "threads": 1,
            }  # fmt: skip
            time_to_score.append_raw(raw, row)
    rows = time_to_score.read_raw(raw)
    assert len(rows) == 9 and {(r["contender"], r["seed"]) for r in rows} >= {("sb3-dqn", 2)}
    page = time_to_score.table(rows, 600.0)
    assert "| `dqnlib:p` | 3 | 2 | 12.0 |" in page
    assert "| `tianshou-dqn` | 3 | 1 | never |" in page  # two of three censored
    assert "Ours / best peer's median: 0.24 (goal at most 1/3: met)" in page  # 12 / 50


def test_contenders_leave_out_a_peer_with_no_settings_for_the_env():
    assert time_to_score.contenders("MountainCar-v0", time_to_score.OURS) == [
        "dqnlib:dqn", "sb3-dqn", "sb3-qrdqn",
    ]  # fmt: skip
    assert "tianshou-dqn" in time_to_score.contenders("Acrobot-v1", time_to_score.OURS)
