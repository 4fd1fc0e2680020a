"""An offline run is a run: gradient steps on the one trainer's axis (eval.csv, checkpoints),
the run directory and outputs of an online run, an exact resume, and a recording of a run's
policy that loads back with its provenance."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("minari")

import torch
from offline_helpers import cartpole_dataset
from resume_helpers import comparable, keep_only_the_first_checkpoint

from dqnlib import build_trainer
from dqnlib.offline.dataset import DatasetError, load_dataset
from dqnlib.offline.source import DatasetSource
from dqnlib.presets.offline import resolve_offline_config
from dqnlib.run.resume import resume_trainer

SMALL = ["network.hidden_sizes=[32]", "eval.episodes=2", "train.log_every_updates=50"]


@pytest.fixture(autouse=True)
def _datasets_here(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))


def test_an_offline_run_counts_gradient_steps_everywhere(tmp_path):
    cartpole_dataset("test/weak-v0", 10, 0.7)
    data = load_dataset("test/weak-v0")
    config = resolve_offline_config(
        "test/weak-v0", "CartPole-v1", "cql", steps=250,
        overrides=[*SMALL, "eval.every_steps=100", "checkpoint.every_steps=100"],
    )  # fmt: skip
    trainer = build_trainer(config, tmp_path / "run", progress=False)
    assert isinstance(trainer.source, DatasetSource)
    assert len(trainer.replay) == data.transitions == trainer.config.replay.capacity
    state = trainer.run()
    assert state.step == 250 and trainer.agent.num_updates == 250 and state.episodes == 0
    run = tmp_path / "run"
    assert pd.read_csv(run / "eval.csv").step.tolist() == [100, 200, 250]  # and at the end
    updates = pd.read_csv(run / "updates.csv")
    assert updates["update"].tolist() == updates.step.tolist() == [50, 100, 150, 200, 250]
    assert "cql_penalty" in updates
    saved = json.loads((run / "config.json").read_text())
    assert saved["offline"]["dataset"] == "test/weak-v0"
    assert saved["replay"]["capacity"] == data.transitions
    assert sorted(p.name for p in (run / "checkpoints").glob("*.pt")) == [
        "ckpt-000000000100.pt",
        "ckpt-000000000200.pt",
        "ckpt-000000000250.pt",
    ]
    assert (run / "model.pt").is_file() and (run / "summary.json").is_file()


@pytest.mark.parametrize(
    ("preset", "extra"),
    [("rem", ["network.head_args.heads=4"]), ("bcq", []),
     ("qr-cql", ["network.head_args.quantiles=8"])],
)  # fmt: skip
def test_an_offline_run_resumes_bit_for_bit(tmp_path, preset, extra):
    cartpole_dataset("test/weak-v0", 6, 0.7)
    config = resolve_offline_config(
        "test/weak-v0", "CartPole-v1", preset, steps=120,
        overrides=[*SMALL, *extra, "eval.every_steps=40", "checkpoint.every_steps=40",
                   "train.log_every_updates=10"],
    )  # fmt: skip
    full, part = tmp_path / "full", tmp_path / "part"
    trainer = build_trainer(config, full, progress=False)
    trainer.run()
    final = {k: v.clone() for k, v in trainer.agent.q_network.state_dict().items()}
    assert keep_only_the_first_checkpoint(full, part) == 40
    resumed, at = resume_trainer(part, progress=False)
    assert at == 40 and resumed.agent.num_updates == 40
    resumed.run()
    for name, value in resumed.agent.q_network.state_dict().items():
        assert torch.equal(value, final[name]), name
    for table in ("eval", "updates"):  # no episodes.csv: an offline run plays no episodes
        pd.testing.assert_frame_equal(comparable(part, table), comparable(full, table))


def test_a_recorded_policy_loads_back_with_its_provenance(tmp_path, capsys):
    cartpole_dataset("test/weak-v0", 4, 0.7)
    config = resolve_offline_config(
        "test/weak-v0", "CartPole-v1", "bc", steps=30, overrides=[*SMALL, "eval.every_steps=0"]
    )
    build_trainer(config, tmp_path / "run", progress=False).run()
    result = subprocess.run(
        [sys.executable, "-m", "dqnlib", "dataset", str(tmp_path / "run"), "--episodes", "3",
         "--epsilon", "0.25", "--out", "test/rec-v0", "--seed", "5"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = load_dataset("test/rec-v0")
    assert len(data.episodes) == 3 and data.env_id == "CartPole-v1"
    assert all(e.terminations[-1] or e.truncations[-1] for e in data.episodes)
    made = data.provenance
    assert made["epsilon"] == 0.25 and made["episodes"] == 3 and made["seed"] == 5
    assert made["run_dir"] == str((tmp_path / "run").resolve()) and made["model"] == "model.pt"
    assert made["config"]["agent"]["rule"]["name"] == "bc"
    assert made["mean_return"] == pytest.approx(data.returns().mean())
    assert f"mean return {data.returns().mean():.1f}" in result.stdout
    from dqnlib.cli import main

    again = main(["dataset", str(tmp_path / "run"), "--episodes", "3", "--epsilon", "0.25",
                  "--out", "test/rec-v0"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert again == 2 and len(err) == 1 and "exists already" in err[0]


def _with_reference_scores(dataset_id, low, high):
    path = load_dataset(dataset_id).path / "metadata.json"
    metadata = json.loads(path.read_text())
    metadata.update(ref_min_score=low, ref_max_score=high)
    path.write_text(json.dumps(metadata))


def test_scores_are_normalised_by_the_datasets_reference_scores(tmp_path):
    cartpole_dataset("test/weak-v0", 4, 0.7)
    _with_reference_scores("test/weak-v0", 10.0, 110.0)
    config = resolve_offline_config(
        "test/weak-v0", "CartPole-v1", "bc", steps=20,
        overrides=[*SMALL, "eval.every_steps=10", "eval.episodes=2"],
    )  # fmt: skip
    build_trainer(config, tmp_path / "run", progress=False).run()
    evals = pd.read_csv(tmp_path / "run" / "eval.csv")
    assert len(evals) == 2
    assert np.allclose(evals.normalized_return, (evals.mean_return - 10.0) / 100.0)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["best_normalized"] == pytest.approx((summary["best_mean"] - 10.0) / 100.0)


def test_a_dataset_without_reference_scores_adds_no_column(tmp_path):
    cartpole_dataset("test/weak-v0", 4, 0.7)
    config = resolve_offline_config(
        "test/weak-v0", "CartPole-v1", "bc", steps=10,
        overrides=[*SMALL, "eval.every_steps=10", "eval.episodes=1"],
    )  # fmt: skip
    build_trainer(config, tmp_path / "run", progress=False).run()
    assert "normalized_return" not in pd.read_csv(tmp_path / "run" / "eval.csv")
    assert "best_normalized" not in json.loads((tmp_path / "run" / "summary.json").read_text())


@pytest.mark.parametrize(("low", "high"), [(10.0, None), (50.0, 50.0), ("a", 1.0)])
def test_unusable_reference_scores_are_refused(low, high):
    cartpole_dataset("test/weak-v0", 2, 0.7)
    _with_reference_scores("test/weak-v0", low, high)
    with pytest.raises(DatasetError, match="ref_min_score"):
        load_dataset("test/weak-v0")
