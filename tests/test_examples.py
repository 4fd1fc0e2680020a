"""Every example runs to completion with a tiny budget (subprocess smoke tests)."""

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parent.parent / "examples"


@pytest.mark.parametrize(
    ("script", "expected"),
    [
        ("cartpole_dqn.py", "greedy evaluation over 10 episodes"),
        pytest.param(
            "cartpole_ddqn.py", "greedy actions for 3 start states", marks=pytest.mark.long
        ),
        pytest.param("cartpole_dueling_ddqn.py", "episodes in 1200 steps", marks=pytest.mark.long),
        ("cartpole_failure_partition.py", "a batch of 64 holds 8 terminal transitions"),
    ],
)
def test_cartpole_examples_run(script, expected, tmp_path):
    args = [sys.executable, str(EXAMPLES / script), "--steps", "1200"]
    if script == "cartpole_dueling_ddqn.py":
        args += ["--run-dir", str(tmp_path / "run")]
    result = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert expected in result.stdout


def test_the_minatar_example_runs(tmp_path):
    pytest.importorskip("minatar")
    args = [sys.executable, str(EXAMPLES / "minatar_dueling_ddqn.py"), "--steps", "1500",
            "--learning-starts", "500"]  # fmt: skip
    result = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "greedy score over 10 episodes" in result.stdout, result.stdout
