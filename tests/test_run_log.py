"""Run logs: byte-exact atomic cut-back, crash during it, symlinks, leftovers, fsync; plots."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

import dqnlib.run.log as run_log
from dqnlib.run.faults import ENV_VAR
from dqnlib.run.log import RunFilesError, RunLogger, check_fresh
from dqnlib.visual.plots import plot_runs

AWKWARD = (0.1 + 0.2, 1 / 3, 1e-17, 2 / 3 * 1e300, -0.0)


def _episode(i):
    row = {"episode": i, "return": AWKWARD[i % len(AWKWARD)] * (i + 1), "step": 10 * i}
    if i != 4:  # a gap: that chunk writes its scores as floats, the first chunk as ints
        row["score"] = 2 * i
    return row


def _write(run_dir, episodes, events=0):
    logger = RunLogger(run_dir, flush_every=3)
    for i in range(episodes):
        logger.log("episodes", _episode(i))
    for i in range(events):
        logger.log("events", {"kind": "note", "message": f'line one, "quoted"\nline {i}'})
    logger.flush()
    return logger


def test_cut_back_keeps_the_rows_byte_for_byte_and_appends_after_them(tmp_path):
    logger = _write(tmp_path, 7, events=2)
    state = logger.state_dict()
    prefix = {t: logger.path(t).read_bytes() for t in ("episodes", "events")}
    for i in range(7, 12):
        logger.log("episodes", _episode(i))
    logger.log("events", {"kind": "later", "message": "x\ny"})
    logger.flush()
    resumed = RunLogger(tmp_path)
    resumed.load_state_dict(state)
    for table, data in prefix.items():
        assert resumed.path(table).read_bytes() == data
    assert not list(tmp_path.glob(".*.tmp"))
    resumed.log("episodes", {"step": 70, "return": 0.5, "episode": 7})  # other column order
    resumed.flush()
    frame = pd.read_csv(tmp_path / "episodes.csv")
    assert list(frame["episode"]) == list(range(8)) and frame["return"].iloc[-1] == 0.5
    assert len(pd.read_csv(tmp_path / "events.csv")) == 2


def test_a_partial_last_line_is_dropped_and_a_short_file_refused(tmp_path):
    logger = _write(tmp_path, 4)
    path = logger.path("episodes")
    full = path.read_bytes()
    path.write_bytes(full + b"4,0.")  # a row cut off mid-way
    RunLogger(tmp_path).load_state_dict({"rows_written": {"episodes": 4}})
    assert path.read_bytes() == full
    path.write_bytes(full[:-3])  # the fourth row lost its end
    with pytest.raises(RunFilesError, match=r"episodes.csv holds 3 complete rows.* counts 4"):
        RunLogger(tmp_path).load_state_dict({"rows_written": {"episodes": 4}})
    assert path.read_bytes() == full[:-3]
    path.unlink()
    with pytest.raises(RunFilesError, match=r"episodes.csv is missing.* counts 4 rows"):
        RunLogger(tmp_path).load_state_dict({"rows_written": {"episodes": 4}})


def test_a_table_cut_to_no_rows_starts_again_with_a_header(tmp_path):
    _write(tmp_path, 2, events=1)
    logger = RunLogger(tmp_path)
    logger.load_state_dict({"rows_written": {"episodes": 2}})
    assert not (tmp_path / "events.csv").exists()
    logger.log("events", {"kind": "k"})
    logger.flush()
    assert (tmp_path / "events.csv").read_text() == "kind\nk\n"


CUT = textwrap.dedent(
    """
    import sys
    from dqnlib.run.log import RunLogger
    RunLogger(sys.argv[1]).load_state_dict({"rows_written": {"episodes": int(sys.argv[2])}})
    """
)


@pytest.mark.parametrize("point", ["run_log.truncate.mid", "run_log.truncate.rename"])
def test_a_kill_during_the_cut_back_leaves_the_old_file_whole(tmp_path, point):
    logger = _write(tmp_path, 3000)
    path = logger.path("episodes")
    old = path.read_bytes()
    kept = old[: old.index(b"\n", len(old) // 2) + 1]  # the header and the first rows
    rows = kept.count(b"\n") - 1
    env = {**os.environ, ENV_VAR: point}
    child = subprocess.run([sys.executable, "-c", CUT, str(tmp_path), str(rows)], env=env)
    assert child.returncode == -signal.SIGKILL
    assert path.read_bytes() == old
    temporary = tmp_path / ".episodes.csv.tmp"
    if point.endswith("mid"):
        assert 0 < temporary.stat().st_size < len(kept)  # killed half way through it
    else:
        assert temporary.read_bytes() == kept
    RunLogger(tmp_path).load_state_dict({"rows_written": {"episodes": 3000}})  # no cut
    assert path.read_bytes() == old and not temporary.exists()
    RunLogger(tmp_path).load_state_dict({"rows_written": {"episodes": rows}})
    assert path.read_bytes() == kept and not temporary.exists()


@pytest.fixture
def outside(tmp_path):
    target = tmp_path / "outside.csv"
    target.write_text("a\n1\n2\n3\n")
    (tmp_path / "run").mkdir()
    return target


def test_a_symlinked_log_file_is_refused_and_its_target_untouched(tmp_path, outside):
    run = tmp_path / "run"
    (run / "updates.csv").symlink_to(outside)
    with pytest.raises(RunFilesError, match=r"updates.csv is a symlink"):
        RunLogger(run)
    (run / "updates.csv").unlink()
    logger = _write(run, 2)
    (run / "updates.csv").symlink_to(outside)
    with pytest.raises(RunFilesError, match=r"updates.csv is a symlink"):
        logger.load_state_dict({"rows_written": {"updates": 1, "episodes": 1}})
    with pytest.raises(RunFilesError, match=r"updates.csv is a symlink"):
        logger.load_state_dict({"rows_written": {"updates": 0}})
    assert (run / "episodes.csv").read_text().count("\n") == 3  # nothing cut
    logger.log("updates", {"a": 4})
    with pytest.raises(RunFilesError, match=r"updates.csv is a symlink"):
        logger.flush()
    assert outside.read_text() == "a\n1\n2\n3\n"


def test_appending_never_follows_a_link_planted_after_the_check(tmp_path, outside, monkeypatch):
    run = tmp_path / "run"
    logger = RunLogger(run)
    (run / "episodes.csv").symlink_to(outside)
    monkeypatch.setattr(run_log, "_check_regular", lambda path: True)
    logger.log("episodes", {"a": 4})
    with pytest.raises(RunFilesError, match=r"episodes.csv is a symlink"):
        logger.flush()
    assert outside.read_text() == "a\n1\n2\n3\n"


def test_leftover_logs_are_refused_rather_than_given_a_second_header(tmp_path):
    check_fresh(tmp_path)
    _write(tmp_path, 2)
    before = (tmp_path / "episodes.csv").read_bytes()
    with pytest.raises(RunFilesError, match=r"already holds episodes.csv from an earlier run"):
        check_fresh(tmp_path)
    logger = RunLogger(tmp_path)
    logger.log("episodes", _episode(0))
    with pytest.raises(RunFilesError, match=r"episodes.csv already holds rows that this run"):
        logger.flush()
    assert (tmp_path / "episodes.csv").read_bytes() == before
    with pytest.raises(RunFilesError, match="is not a directory"):
        RunLogger(tmp_path / "episodes.csv")


def test_fsync_writes_pending_rows_and_syncs_every_written_file(tmp_path, monkeypatch):
    logger = RunLogger(tmp_path)
    logger.log("episodes", _episode(0))
    logger.log("events", {"kind": "k"})
    synced = []
    real_fsync = os.fsync

    def record(fd):
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", record)
    logger.fsync()
    final = [path for path in synced if not Path(path).name.startswith(".")]  # not temporaries
    assert set(final) == {
        str(p) for p in (tmp_path / "episodes.csv", tmp_path / "events.csv", tmp_path)
    }
    assert logger.state_dict()["rows_written"] == {"episodes": 1, "updates": 0, "eval": 0,
                                                   "events": 1, "throughput": 0}  # fmt: skip
    assert len(pd.read_csv(tmp_path / "episodes.csv")) == 1


def test_a_log_file_first_appears_with_its_header_and_rows(tmp_path, monkeypatch):
    """A reader polling a live run (a dashboard, a test) never finds a log file empty: the
    first chunk is written to a temporary and renamed; only the temporary is created."""
    created = []
    real_open = os.open

    def record(path, flags, *args):
        if flags & os.O_CREAT:
            created.append(Path(path).name)
        return real_open(path, flags, *args)

    monkeypatch.setattr(os, "open", record)
    logger = RunLogger(tmp_path, flush_every=1)
    logger.log("events", {"kind": "started"})
    logger.log("events", {"kind": "stopped", "pid": 7})  # widens the file: a rename as well
    assert "events.csv" not in created and created
    assert (tmp_path / "events.csv").read_text() == "kind,pid\nstarted,\nstopped,7\n"


def _plot_run(tmp_path):
    run = tmp_path / "run"
    _write(run, 5)
    return run


def test_plot_refuses_a_window_below_one_before_writing(tmp_path):
    run = _plot_run(tmp_path)
    with pytest.raises(ValueError, match="window must be >= 1, got 0"):
        plot_runs([run], tmp_path / "fig.png", window=0)
    assert not (tmp_path / "fig.png").exists()


@pytest.mark.parametrize(("out", "written"), [("fig", "fig.png"), ("fig.pdf", "fig.pdf")])
def test_plot_returns_the_path_it_wrote(tmp_path, out, written):
    run = _plot_run(tmp_path)
    path = plot_runs([run], tmp_path / "plots" / out, window=2)
    assert path == tmp_path / "plots" / written
    assert [p.name for p in (tmp_path / "plots").iterdir()] == [written]


def test_a_column_first_seen_in_a_later_chunk_widens_the_file_and_loses_nothing(tmp_path):
    logger = RunLogger(tmp_path)
    logger.log("events", {"kind": "actor_started", "step": 0, "pid": 11})
    logger.flush()
    logger.log("events", {"kind": "resume", "step": 5, "change": "agent.lr 0.1 -> 0.2"})
    logger.log("events", {"kind": "actor_lost", "step": 9, "pid": 12, "note": "a, b"})
    logger.flush()
    text = (tmp_path / "events.csv").read_text()
    assert text.splitlines()[0] == "kind,step,pid,change,note"
    events = pd.read_csv(tmp_path / "events.csv")
    assert events["change"].tolist()[1] == "agent.lr 0.1 -> 0.2"
    assert events["note"].tolist()[2] == "a, b" and events["pid"].tolist()[::2] == [11, 12]
    assert logger.state_dict()["rows_written"]["events"] == 3
    assert not list(tmp_path.glob(".*tmp*"))
