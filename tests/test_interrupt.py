"""SIGTERM (or Ctrl-C) ends ``dqnlib train`` at the end of its step: one line on stderr, exit
code 128 + the signal, the logs on disk, a checkpoint where it stopped (none had been written),
and ``--resume`` continues from it. The Ray backend's runs: tests/test_distributed_ray.py."""

from __future__ import annotations

import signal

import pandas as pd
from hostile_helpers import ckpt_steps
from signal_helpers import TINY, signal_group, start_train, wait_for

from dqnlib.cli import main


def test_sigterm_ends_a_run_with_a_checkpoint_and_one_line_and_resume_continues(tmp_path):
    run = tmp_path / "run"
    proc = start_train(["CartPole-v1", *TINY, "--run-dir", str(run)], tmp_path)
    wait_for(proc, (run / "episodes.csv").exists)  # 200 episodes, no checkpoint yet
    out, err = signal_group(proc, signal.SIGTERM)
    assert proc.returncode == 143, out + err
    (line,) = err.splitlines()
    assert line.startswith("interrupted (SIGTERM) at env step ") and "checkpoint written" in line
    assert f"dqnlib train --resume {run} continues the run" in line
    (step,) = ckpt_steps(run)
    episodes = pd.read_csv(run / "episodes.csv")  # every episode before the signal
    assert len(episodes) >= 200 and episodes["step"].max() <= step
    assert main(["train", "--resume", str(run), "--steps", str(step + 100), "--no-progress"]) == 0
    after = pd.read_csv(run / "episodes.csv")
    assert after["episode"].tolist() == list(range(len(after))) and len(after) > len(episodes)
