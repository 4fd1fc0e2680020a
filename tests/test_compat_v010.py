"""Files written by dqnlib 0.1.0 (tests/data/v0.1.0-run, made by commit 36f4641): its model.pt
and config.json load, its CSVs plot, and its checkpoints are refused by name."""

import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from dqnlib.model_io import load_model
from dqnlib.run.resume import load_config
from dqnlib.visual.plots import load_run

RUN = Path(__file__).parent / "data" / "v0.1.0-run"


def test_a_0_1_0_model_loads_with_its_config_migrated():
    network, config = load_model(RUN / "model.pt")
    assert config.agent.rule.name == "td" and config.agent.rule.args["target"] == "dqn"
    assert config.network.hidden_sizes == (8,)
    with torch.no_grad():
        q = network(torch.zeros(3, 4))
    assert q.shape == (3, 2) and torch.isfinite(q).all()
    assert not network.training


def test_a_0_1_0_config_json_and_csvs_are_read():
    config = load_config(RUN)
    assert config.replay.sampler.name == "uniform" and config.replay.capacity == 400
    episodes, _ = load_run(RUN)  # 0.1.0 named the column "return"
    assert "episode_return" in episodes.columns and (episodes["episode_return"] > 0).all()
    np.testing.assert_array_equal(episodes["episode_return"], episodes["length"])  # CartPole


def test_resuming_a_0_1_0_run_is_refused_by_name_and_touches_nothing(tmp_path):
    run = tmp_path / "run"
    shutil.copytree(RUN, run)
    digest = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in run.rglob("*") if p.is_file()}
    result = subprocess.run([sys.executable, "-m", "dqnlib", "train", "--resume", str(run)],
                            capture_output=True, text=True, timeout=300)  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert "written by dqnlib 0.1.0" in result.stderr and "Traceback" not in result.stderr
    after = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in run.rglob("*") if p.is_file()}
    assert after == digest
