"""Crash survival: training killed with SIGKILL at random moments resumes and finishes."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from dqnlib.run.checkpoint import CheckpointManager

KILLS = 4
TOTAL = 4000


def start(args):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "dqnlib", "train", *args, "--no-progress"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
    )  # fmt: skip


@pytest.mark.soak
def test_sigkill_at_random_moments_then_resume_finishes_with_every_episode_once(tmp_path):
    run_dir = tmp_path / "run"
    manager = CheckpointManager(run_dir / "checkpoints")
    rng = np.random.default_rng(0)
    first = [
        "CartPole-v1", "--preset", "dqn", "--seed", "5", "--steps", str(TOTAL),
        "--run-dir", str(run_dir),
        "--set", "network.hidden_sizes=[32]", "--set", "checkpoint.every_steps=250",
        "--set", "eval.every_steps=0", "--set", "early_stop.threshold=null",
    ]  # fmt: skip
    proc = start(first)
    outcomes = []
    # Each kill lands at a random moment up to a quarter second after the run passed a
    # checkpoint drawn at random from 500..2500 steps: 1,500 steps or more before its end
    # (seconds of training on any CPU), so the run is killed KILLS times on every machine.
    targets = sorted(rng.choice(np.arange(500, 2501, 250), KILLS, replace=False))
    for target in targets:
        deadline = time.monotonic() + 300
        while not manager.steps() or manager.steps()[-1] < target:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, f"no checkpoint at step {target} in 300 s"
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 0.25))
        assert proc.poll() is None, "the run ended before it was killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        outcomes.append(manager.steps()[-1])
        proc = start(["--resume", str(run_dir)])
    assert proc.wait(timeout=300) == 0, proc.stderr.read().decode()
    assert len(outcomes) == KILLS
    # Every checkpoint on disk is whole: its manifest's checksum matches.
    for step in manager.steps():
        manager.load(step)
    assert not list((run_dir / "checkpoints").glob(".*tmp*"))
    episodes = pd.read_csv(run_dir / "episodes.csv")
    assert list(episodes["episode"]) == list(range(len(episodes)))
    assert episodes["step"].is_monotonic_increasing and episodes["step"].iloc[-1] <= TOTAL
    # The newest checkpoint holds the end of the run, or (the one env caught mid-episode at
    # the end) the last one taken at an episode boundary, which a resume replays from.
    newest = manager.steps()[-1]
    assert newest == TOTAL or (
        newest < TOTAL and manager.load(newest)["source"]["pending_reset"].all()
    )
    assert json.loads((run_dir / "config.json").read_text())["seed"] == 5
