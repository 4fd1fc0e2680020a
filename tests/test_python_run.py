"""A run started from Python is a whole run: the README's ten lines leave what ``dqnlib train``
leaves (model.pt, the plot, summary.json), and ``dqnlib eval`` plays it."""

from __future__ import annotations

import json

import dqnlib
from dqnlib import build_trainer
from dqnlib.cli import main

FILES = ("config.json", "episodes.csv", "updates.csv", "model.pt", "episodes.png", "summary.json")


def test_the_readme_python_run_leaves_the_cli_files_and_evaluates(tmp_path, capsys):
    config = dqnlib.resolve_config("CartPole-v1", "dueling-ddqn", seed=0, steps=1_500)
    run_dir = tmp_path / "cartpole"
    trainer = build_trainer(config, run_dir=run_dir, progress=False)
    state = trainer.run()
    trainer.close()
    assert all((run_dir / name).is_file() for name in FILES)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary == trainer.outputs | {"files": summary["files"]}
    assert (summary["env_steps"], summary["episodes"]) == (state.step, state.episodes)
    assert summary["updates"] == trainer.agent.num_updates > 0
    assert summary["files"]["model.pt"] == str(run_dir / "model.pt")
    capsys.readouterr()
    assert main(["eval", str(run_dir), "--episodes", "2", "--seed", "3"]) == 0
    assert "CartPole-v1: mean return" in capsys.readouterr().out


def test_the_cli_prints_the_summary_the_run_wrote(tmp_path, capsys):
    run_dir = tmp_path / "cli"
    args = ["train", "CartPole-v1", "--steps", "600", "--run-dir", str(run_dir), "--no-progress",
            "--set", "eval.every_steps=0", "--set", "early_stop.threshold=null"]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    summary = json.loads((run_dir / "summary.json").read_text())
    assert f"done: {summary['env_steps']} steps, {summary['episodes']} episodes" in out
    assert all(name in summary["files"] for name in ("config.json", "model.pt", "plot"))
    assert summary["start_seconds"] is None  # a Ray run's start; nothing to start here
