"""An experiment run as Ray tasks (``--ray``) on a local Ray: every run trains, the
experiment resumes like the process pool's, and no Ray process is left. Skipped without the
distributed extra. In the slow tier (two Ray starts and four runs: minutes on 2 cores)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from ray_helpers import processes_mentioning

pytest.importorskip("ray")

from dqnlib.experiments import load_spec
from dqnlib.experiments.runner import run_dir_of


@pytest.mark.long
def test_an_experiment_runs_as_ray_tasks_and_resumes(tmp_path):
    file = tmp_path / "e.json"
    file.write_text(
        json.dumps(
            {
                "name": "ray-tiny",
                "env": "CartPole-v1",
                "seeds": 2,
                "steps": 600,
                "set": [
                    "network.hidden_sizes=[32]",
                    "train.learning_starts=100",
                    "eval.every_steps=300",
                    "eval.episodes=2",
                    "early_stop.threshold=null",
                    "checkpoint.every_steps=300",
                ],
                "conditions": [{"name": "ddqn", "preset": "ddqn"}],
            }
        )
    )
    exp = tmp_path / "exp"
    command = [
        sys.executable,
        "-m",
        "dqnlib",
        "experiment",
        str(file),
        "--jobs",
        "2",
        "--ray",
        "--out",
        str(exp),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "done: 2 trained" in done.stdout
    spec = load_spec(file)
    for run in spec.runs():
        run_dir = run_dir_of(exp, run)
        assert (run_dir / "done.json").is_file() and (run_dir / "model.pt").is_file()
        log = exp / "logs" / f"{run.key.replace('/', '__')}.log"
        assert "done: 600 steps" in log.read_text()
    temp_dir = done.stdout.split("its files in ")[1].split()[0]
    assert not processes_mentioning(temp_dir), processes_mentioning(temp_dir)
    (run_dir_of(exp, spec.runs()[0]) / "done.json").unlink()  # as if it broke at the end
    again = subprocess.run(command, capture_output=True, text=True, timeout=400)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "done: 1 trained" in again.stdout and "1 finished earlier" in again.stdout
