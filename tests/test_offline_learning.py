"""Offline learning on a tiny budget: discrete CQL, from a weak CartPole dataset (a good
hand-written policy with 70 % of its actions random), plays well above the data's mean."""

from __future__ import annotations

import pandas as pd
import pytest

pytest.importorskip("minari")

from learning_seeds import seed
from offline_helpers import cartpole_dataset

from dqnlib import build_trainer
from dqnlib.presets.offline import resolve_offline_config


@pytest.mark.learning
def test_cql_beats_a_weak_datasets_mean(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    data_mean = cartpole_dataset("test/weak-v0", 100, 0.7, seed=0)  # about 53
    assert data_mean < 80
    config = resolve_offline_config(
        "test/weak-v0", "CartPole-v1", "cql", seed=seed(0), steps=2000,
        overrides=["network.hidden_sizes=[64,64]", "eval.every_steps=500", "eval.episodes=10",
                   "checkpoint.every_steps=0", "agent.lr=1e-3"],  # the online rate: a tiny budget
    )  # fmt: skip
    build_trainer(config, tmp_path / "run", progress=False).run()
    evals = pd.read_csv(tmp_path / "run" / "eval.csv")
    later = evals[evals.step > 1000].mean_return.mean()  # the second half's evaluations
    assert later >= 1.5 * data_mean, evals.mean_return.tolist()
