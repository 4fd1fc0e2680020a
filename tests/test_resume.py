"""Resume: exact continuation from an episode-boundary checkpoint, CLI --resume, mismatches."""

import json
import shutil

import pandas as pd
import pytest
import torch

from dqnlib.build import RunDirError, build_trainer, resume_trainer
from dqnlib.checkpoint import CheckpointManager
from dqnlib.cli import main, resolve_config


def config(steps=2400):
    return resolve_config(
        "CartPole-v1",
        "ddqn-failure",
        seed=3,
        steps=steps,
        overrides=[
            "network.hidden_sizes=[32]",
            "replay.sampler=prioritized",
            "eval.every_steps=600",
            "eval.episodes=2",
            "early_stop.threshold=null",
            "checkpoint.every_steps=700",
            "checkpoint.keep=5",
            "train.learning_starts=200",
            "train.log_every_updates=50",
        ],
    )


def comparable(run_dir, table):
    frame = pd.read_csv(run_dir / f"{table}.csv")
    return frame.drop(columns=[c for c in ("wall_time", "train_seconds") if c in frame])


def test_resumed_run_reproduces_the_uninterrupted_run_bitwise(tmp_path):
    full = tmp_path / "full"
    trainer = build_trainer(config(), full, progress=False)
    trainer.run()
    final = {k: v.clone() for k, v in trainer.agent.q_network.state_dict().items()}
    steps = CheckpointManager(full / "checkpoints").steps()
    assert len(steps) >= 3 and steps[-1] == 2400
    # Keep only the first checkpoint (taken at an episode boundary after step 700).
    part = tmp_path / "part"
    shutil.copytree(full, part)
    manager = CheckpointManager(part / "checkpoints")
    first = manager.steps()[0]
    assert 700 <= first < 1400
    for step in manager.steps()[1:]:
        (part / "checkpoints" / f"ckpt-{step:012d}.pt").unlink()
        (part / "checkpoints" / f"ckpt-{step:012d}.json").unlink()
    resumed, at = resume_trainer(part, progress=False)
    assert at == first
    resumed.run()
    for name, value in resumed.agent.q_network.state_dict().items():
        assert torch.equal(value, final[name]), name
    for table in ("episodes", "eval", "updates"):
        pd.testing.assert_frame_equal(comparable(part, table), comparable(full, table))


def test_cli_resume_extends_a_finished_run(tmp_path):
    run_dir = tmp_path / "run"
    build_trainer(config(steps=900), run_dir, progress=False).run()
    episodes_before = len(pd.read_csv(run_dir / "episodes.csv"))
    assert main(["train", "--resume", str(run_dir), "--steps", "1500", "--no-progress"]) == 0
    episodes = pd.read_csv(run_dir / "episodes.csv")
    assert len(episodes) > episodes_before
    assert list(episodes["episode"]) == list(range(len(episodes)))
    assert CheckpointManager(run_dir / "checkpoints").steps()[-1] == 1500


def test_training_into_a_used_run_dir_is_refused(tmp_path):
    run_dir = tmp_path / "run"
    build_trainer(config(steps=300), run_dir, progress=False).run()
    with pytest.raises(RunDirError, match="already holds a run"):
        build_trainer(config(steps=300), run_dir, progress=False)


def test_resuming_into_a_different_network_names_the_mismatch(tmp_path):
    run_dir = tmp_path / "run"
    build_trainer(config(steps=300), run_dir, progress=False).run()
    saved = json.loads((run_dir / "config.json").read_text())
    saved["network"]["hidden_sizes"] = [16]
    (run_dir / "config.json").write_text(json.dumps(saved))
    with pytest.raises(
        RunDirError, match=r"parameter head.linear.weight has shape \[2, 32\] there but \[2, 16\]"
    ):
        resume_trainer(run_dir, progress=False)


def test_resume_errors_are_one_line(tmp_path, capsys):
    assert main(["train", "--resume", str(tmp_path / "nothing")]) == 2
    assert "not a dqnlib run directory" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path), "--seed", "1"]) == 2
    assert "--resume uses the run's own config" in capsys.readouterr().err
