"""Keep the best: without an early stop, the best finite greedy evaluation's networks go to
model_best.pt as they are evaluated; model.pt stays the final networks; ``eval --best``."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import torch

import dqnlib
from dqnlib import build_trainer
from dqnlib.builders import make_env
from dqnlib.cli import main
from dqnlib.evaluation import evaluate, greedy_policy
from dqnlib.model_io import load_model


def _run(tmp_path, *overrides: str, steps: int = 1_200):
    config = dqnlib.resolve_config(
        "CartPole-v1", "dueling-ddqn", seed=0, steps=steps,
        overrides=["eval.every_steps=300", "eval.episodes=3", "early_stop.threshold=null",
                   *overrides],
    )  # fmt: skip
    run_dir = tmp_path / "run"
    trainer = build_trainer(config, run_dir=run_dir, progress=False)
    trainer.run()
    trainer.close()
    return run_dir


def test_the_best_evaluation_is_kept_and_played(tmp_path, capsys):
    run_dir = _run(tmp_path)
    evals = pd.read_csv(run_dir / "eval.csv")
    best = evals.loc[evals["mean_return"].idxmax()]  # the first of equal means
    record = json.loads(torch.load(run_dir / "model_best.pt", weights_only=True)["meta"])
    assert (record["best_step"], record["best_mean"]) == (best["step"], best["mean_return"])
    summary = json.loads((run_dir / "summary.json").read_text())
    assert (summary["best_step"], summary["best_mean"]) == (best["step"], best["mean_return"])
    # the file holds the networks that were evaluated: replaying that evaluation's episodes
    # (evaluation i plays seed + 1,000,000 + 10,000 i) gives its mean again
    network, config = load_model(run_dir / "model_best.pt")
    index = int(evals["mean_return"].idxmax())
    seed = config.seed + 1_000_000 + 10_000 * index
    returns = evaluate(greedy_policy(network), make_env("CartPole-v1"), 3, seed=seed)
    assert sum(returns) / 3 == pytest.approx(best["mean_return"])
    final, _ = load_model(run_dir / "model.pt")
    if index < len(evals) - 1:  # a later, worse evaluation: model.pt is not the best
        assert not all(map(torch.equal, final.state_dict().values(), network.state_dict().values()))
    assert summary["files"]["model_best.pt"] == str(run_dir / "model_best.pt")
    capsys.readouterr()
    assert main(["eval", str(run_dir), "--best", "--episodes", "2"]) == 0
    assert "CartPole-v1: mean return" in capsys.readouterr().out


def test_a_resumed_run_keeps_its_best(tmp_path):
    run_dir = _run(tmp_path, "checkpoint.every_steps=300", steps=900)
    assert main(["train", "--resume", str(run_dir), "--steps", "1500", "--no-progress"]) == 0
    evals = pd.read_csv(run_dir / "eval.csv")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["best_mean"] == evals["mean_return"].max()
    assert summary["best_step"] == evals.loc[evals["mean_return"].idxmax(), "step"]


@pytest.mark.parametrize("setting", ["early_stop.threshold=500", "eval.keep_best=false"])
def test_no_best_is_kept_with_an_early_stop_or_when_off(tmp_path, capsys, setting):
    run_dir = _run(tmp_path, setting, steps=600)
    assert not (run_dir / "model_best.pt").exists()
    assert main(["eval", str(run_dir), "--best"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "no model_best.pt" in error[0]
