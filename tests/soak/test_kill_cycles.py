"""Soak tier (issue 16): training killed over and over, then resumed, ends exactly where an
uninterrupted run ends.

Not part of the default run (``-m 'not soak and not long'`` in pyproject's addopts); run it
with ``python -m pytest -q -m "soak or long"`` (``.ci/run`` does, after the README's command).
It takes several minutes on 2 cores.

Two kinds of cycles on a one-env CartPole run with a checkpoint every 150 steps, each on three
configs (``CONFIGS``): one acting at random, whose episodes all end before a due checkpoint
stops waiting for an episode's end, one learning, whose long episodes get checkpoints taken
mid-episode, and an ``r2d2`` one (recurrent states and pending sequences in each checkpoint):

- SIGKILL at a random moment (seeded draws): mostly shortly after the resumed process wrote a
  checkpoint, sometimes at any moment after its start (imports, loading, the CSV cut-back);
- kills at the fault-injection points (``DQNLIB_FAULT``, see ``dqnlib/run/faults.py``) that random
  timing almost never reaches: inside the resume's CSV cut-back (half way through the
  temporary file, and before its rename) and inside checkpoint pruning.

At the end the run must equal an uninterrupted run of the same config: every logged value
(wall-clock columns aside) byte for byte, every episode index once, the same final weights.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from dqnlib.run.checkpoint import CheckpointManager

pytestmark = pytest.mark.soak

TOTAL = 6000
SEGMENTS = (1500, 3000, 4500, TOTAL)  # the fault test grows the run by --steps in these
RANDOM_KILLS = 20
FAULTS_IN_CUT_BACK = ("run_log.truncate.mid", "run_log.truncate.rename")
LOGS = ("episodes", "updates", "eval", "events")
BASE = [
    "CartPole-v1", "--seed", "3",
    "--set", "eval.every_steps=0", "--set", "early_stop.threshold=null",
    "--set", "checkpoint.every_steps=150", "--set", "network.hidden_sizes=[32]",
    "--set", "train.learning_starts=200", "--set", "train.num_envs=1", "--no-progress",
]  # fmt: skip
CONFIGS = {
    # Acting at random (epsilon 1 throughout, still learning): episodes stay far shorter than
    # the checkpoint interval, so every checkpoint waits for an episode's end.
    "short-episodes": [*BASE, "--set", "exploration.eps_start=1.0",
                       "--set", "exploration.eps_end=1.0"],
    # The default epsilon schedule: the agent learns and its episodes outgrow the interval, so
    # some checkpoints are taken mid-episode (a due checkpoint waits at most every_steps).
    "learning": BASE,
    # r2d2 (issue 35): an LSTM actor whose states, and the sequences cut so far, a checkpoint
    # taken mid-episode must carry; short sequences with overlap and burn-in, so most
    # checkpoints fall inside one.
    "r2d2": [*BASE, "--preset", "r2d2", "--set", "network.recurrent_size=16",
             "--set", "sequence.length=20", "--set", "sequence.overlap=10",
             "--set", "sequence.burn_in=10", "--set", "train.batch_size=8"],
}  # fmt: skip
WALL_CLOCK = {"wall_time", "train_seconds", "eval_seconds"}


def child_env(fault: str | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DQNLIB_DEBUG", "DQNLIB_FAULT")}
    env.update(PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    if fault is not None:
        env["DQNLIB_FAULT"] = fault
    return env


def start(cwd: Path, args: list[str], fault: str | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dqnlib", "train", *args], cwd=cwd, env=child_env(fault),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def finish(proc: subprocess.Popen, timeout: float = 600) -> tuple[int, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, f"exit code {proc.returncode}\n--- stdout\n{out}\n--- stderr\n{err}"


def resume_args(run: Path, target: int) -> list[str]:
    """``--resume RUN``, with ``--steps`` only while config.json does not hold the target yet
    (once a resume has taken the new total, a plain ``--resume`` must keep it)."""
    total = json.loads((run / "config.json").read_text())["train"]["total_steps"]
    steps = [] if total == target else ["--steps", str(target)]
    return ["--resume", str(run), "--no-progress", *steps]


def logged_values(path: Path) -> str:
    """A CSV's text with the wall-clock columns (wall_time, *_seconds) dropped."""
    rows = list(csv.reader(io.StringIO(path.read_text(), newline="")))
    if not rows:
        return ""
    keep = [i for i, name in enumerate(rows[0])
            if name not in WALL_CLOCK and not name.endswith("_seconds")]  # fmt: skip
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows([[r[i] for i in keep] for r in rows])
    return out.getvalue()


def csv_rows(path: Path) -> int:
    if not path.exists():
        return 0
    return max(len(list(csv.reader(io.StringIO(path.read_text(), newline="")))) - 1, 0)


def csv_bytes(run: Path) -> dict[str, bytes]:
    return {t: (run / f"{t}.csv").read_bytes() for t in LOGS if (run / f"{t}.csv").exists()}


def needs_cut_back(run: Path) -> bool:
    """Whether a resume must cut a CSV back: it holds rows the newest checkpoint does not count."""
    state, _ = CheckpointManager(run / "checkpoints").load_latest()
    counted = state["logger"]["rows_written"]
    return any(csv_rows(run / f"{t}.csv") > int(counted.get(t, 0)) for t in LOGS)


def weights(run: Path) -> dict[str, torch.Tensor]:
    return torch.load(run / "model.pt", map_location="cpu", weights_only=True)["state_dict"]


def events(path: Path) -> list[dict[str, str]]:
    """events.csv's rows, empty cells left out, without the ``resume`` rows naming the newer
    checkpoints a resume removed (which a kill's timing decides)."""
    rows = list(csv.DictReader(path.open(newline=""))) if path.exists() else []
    rows = [{k: v for k, v in row.items() if v != ""} for row in rows]
    return [row for row in rows if not row.get("change", "").endswith("superseded, removed")]


def assert_same_as_uninterrupted(
    run: Path, reference: Path, extensions: tuple[int, ...] = ()
) -> None:
    """Equal to the uninterrupted run; a run extended by ``--resume --steps`` through the
    totals ``extensions`` has, besides, one ``resume`` event per extension recording the
    changed ``train.total_steps`` (issue 16: an allowed change is recorded as an event)."""
    episodes = [int(r["episode"]) for r in csv.DictReader((run / "episodes.csv").open())]
    assert episodes == list(range(len(episodes))), "episode indices lost or duplicated"
    ours = events(run / "events.csv")
    recorded = [row for row in ours if row["kind"] == "resume"
                and row.get("change", "").startswith("train.total_steps ")]  # fmt: skip
    expected = [f"train.total_steps {a} -> {b}" for a, b in itertools.pairwise(extensions)]
    assert [row["change"] for row in recorded] == expected, "the extensions' events"
    assert [row for row in ours if row not in recorded] == events(reference / "events.csv")
    for table in LOGS:
        if table == "events":
            continue  # compared above, row by row
        ours, theirs = run / f"{table}.csv", reference / f"{table}.csv"
        assert ours.exists() == theirs.exists(), f"{table}.csv exists in only one of the runs"
        if ours.exists():
            assert logged_values(ours) == logged_values(theirs), f"{table}.csv differs"
    assert json.loads((run / "config.json").read_text()) == json.loads(
        (reference / "config.json").read_text()
    ), "config.json differs"
    ours, theirs = weights(run), weights(reference)
    assert ours.keys() == theirs.keys()
    for name in ours:
        assert torch.equal(ours[name], theirs[name]), f"model.pt weights {name} differ"
    manager = CheckpointManager(run / "checkpoints")
    for step in manager.steps():
        manager.load(step)  # every checkpoint left is intact
    left = [p.name for p in [*run.glob(".*tmp*"), *(run / "checkpoints").glob(".*tmp*")]]
    assert left == [], f"temporary files left: {left}"
    assert not (run / ".lock").exists(), "the lock outlived its process"


def wait_for_checkpoint(manager: CheckpointManager, proc: subprocess.Popen, after: int) -> bool:
    """Wait until a checkpoint newer than ``after`` exists; False when the process ended."""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return False
        steps = manager.steps()
        if steps and steps[-1] > after:
            return True
        time.sleep(0.02)
    raise AssertionError("no new checkpoint within 300 s")


@pytest.fixture(scope="module", params=list(CONFIGS))
def config(request: pytest.FixtureRequest) -> list[str]:
    return CONFIGS[request.param]


@pytest.fixture(scope="module")
def uninterrupted(config: list[str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    cwd = tmp_path_factory.mktemp("uninterrupted")
    run = cwd / "run"
    rc, text = finish(start(cwd, [*config, "--steps", str(TOTAL), "--run-dir", str(run)]))
    assert rc == 0, text
    return run


def test_random_sigkill_cycles_then_resume_equal_an_uninterrupted_run(
    tmp_path: Path, config: list[str], uninterrupted: Path
) -> None:
    run = tmp_path / "run"
    manager = CheckpointManager(run / "checkpoints")
    rng = np.random.default_rng(16)
    started = time.monotonic()
    proc = start(tmp_path, [*config, "--steps", str(TOTAL), "--run-dir", str(run)])
    landed = {"random": 0, "checkpoint.prune": 0}
    cycles = 0
    to_first_checkpoint = 0.0  # this machine's start-up and first interval, measured below
    while True:
        cycles += 1
        assert cycles < 200, "the run never reached its total"
        newest = manager.steps()[-1] if manager.steps() else 0
        if cycles % 5 == 0:  # anywhere after the start: imports, loading, cut-back, training
            time.sleep(rng.uniform(0.1, 1.2) * to_first_checkpoint)
        elif not wait_for_checkpoint(manager, proc, newest):
            break
        else:
            if cycles == 1:
                to_first_checkpoint = time.monotonic() - started
            time.sleep(rng.uniform(0.0, 0.2))  # shortly after a checkpoint, at a random moment
        if proc.poll() is not None:
            break
        proc.send_signal(signal.SIGKILL)
        rc, text = finish(proc)
        assert rc == -signal.SIGKILL, text
        landed["random"] += 1
        fault = "checkpoint.prune" if cycles % 4 == 0 else None
        proc = start(tmp_path, resume_args(run, TOTAL), fault=fault)
        if fault is not None:
            rc, text = finish(proc)
            if rc == -signal.SIGKILL:
                landed[fault] += 1
            else:  # it finished before any pruning: only near the end of the run
                assert rc == 0, text
            proc = start(tmp_path, resume_args(run, TOTAL))
    rc, text = finish(proc)
    assert rc == 0, text
    assert f"done: {TOTAL} steps" in text, text
    assert landed["random"] >= RANDOM_KILLS, f"only {landed} kills landed"
    assert landed["checkpoint.prune"] >= 3, f"only {landed} kills landed"
    assert_same_as_uninterrupted(run, uninterrupted)


def test_kills_inside_the_csv_cut_back_and_checkpoint_pruning_then_resume_equal_an_uninterrupted_run(  # noqa: E501
    tmp_path: Path, config: list[str], uninterrupted: Path
) -> None:
    """The run grows by ``--resume --steps`` in segments; each extension first cuts the CSVs
    back to the newest checkpoint (a one-env run keeps its last episode-boundary checkpoint
    as the newest), and is killed inside that cut-back at each fault point in turn, then
    inside pruning, then at a random moment, before it may finish."""
    run = tmp_path / "run"
    manager = CheckpointManager(run / "checkpoints")
    rng = np.random.default_rng(61)
    first = [*config, "--steps", str(SEGMENTS[0]), "--run-dir", str(run)]
    rc, text = finish(start(tmp_path, first))
    assert rc == 0, text
    landed = dict.fromkeys([*FAULTS_IN_CUT_BACK, "checkpoint.prune", "random"], 0)
    cut_backs = 0
    for target in SEGMENTS[1:]:
        cut = needs_cut_back(run)
        cut_backs += cut
        for fault in FAULTS_IN_CUT_BACK:
            if not cut:
                break
            before = csv_bytes(run)
            rc, text = finish(start(tmp_path, resume_args(run, target), fault=fault))
            assert rc == -signal.SIGKILL, f"{fault} was not reached in a needed cut-back\n{text}"
            landed[fault] += 1
            assert csv_bytes(run) == before, f"a kill at {fault} changed the CSVs"
        rc, text = finish(start(tmp_path, resume_args(run, target), fault="checkpoint.prune"))
        assert rc == -signal.SIGKILL, f"checkpoint.prune was not reached\n{text}"
        landed["checkpoint.prune"] += 1
        proc = start(tmp_path, resume_args(run, target))
        if wait_for_checkpoint(manager, proc, manager.steps()[-1]):
            time.sleep(rng.uniform(0.0, 0.4))
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                finish(proc)
                landed["random"] += 1
                proc = start(tmp_path, resume_args(run, target))
        rc, text = finish(proc)
        assert rc == 0, text
        assert f"done: {target} steps" in text, text
    assert cut_backs >= 2, f"only {cut_backs} of {len(SEGMENTS) - 1} extensions needed a cut-back"
    assert_same_as_uninterrupted(run, uninterrupted, extensions=SEGMENTS)
