"""Resume: exact continuation from an episode-boundary checkpoint, CLI --resume, mismatches."""

import json
import subprocess
import sys

import pandas as pd
import pytest
from resume_helpers import assert_resume_reproduces, keep_only_the_first_checkpoint

from dqnlib import build_trainer
from dqnlib.cli import main
from dqnlib.config import config_from_dict
from dqnlib.presets import resolve_config
from dqnlib.run.checkpoint import CheckpointManager
from dqnlib.run.resume import RunDirError, check_compatible, config_changes, resume_trainer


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


def newest_is_the_end_or_a_boundary(run_dir, total):
    """The newest checkpoint holds the end of the run, or (one env caught mid-episode at the
    end) the last checkpoint taken at an episode boundary, which a resume replays from."""
    manager = CheckpointManager(run_dir / "checkpoints")
    newest = manager.steps()[-1]
    if newest == total:
        return True
    return newest < total and bool(manager.load(newest)["source"]["pending_reset"].all())


def test_resumed_run_reproduces_the_uninterrupted_run_bitwise(tmp_path):
    full = tmp_path / "full"
    trainer = build_trainer(config(), full, progress=False)
    trainer.run()
    final = {k: v.clone() for k, v in trainer.agent.q_network.state_dict().items()}
    steps = CheckpointManager(full / "checkpoints").steps()
    assert len(steps) >= 3 and newest_is_the_end_or_a_boundary(full, 2400)
    if not trainer.collector.at_episode_boundary:  # CartPole's last episode runs past 2400
        assert steps[-1] < 2400
    # Keep only the first checkpoint (taken at an episode boundary after step 700).
    part = tmp_path / "part"
    first = keep_only_the_first_checkpoint(full, part)
    assert 700 <= first < 1400
    assert_resume_reproduces(full, part, final, first)


def test_cli_resume_extends_a_finished_run(tmp_path):
    run_dir = tmp_path / "run"
    build_trainer(config(steps=900), run_dir, progress=False).run()
    episodes_before = len(pd.read_csv(run_dir / "episodes.csv"))
    assert main(["train", "--resume", str(run_dir), "--steps", "1500", "--no-progress"]) == 0
    episodes = pd.read_csv(run_dir / "episodes.csv")
    assert len(episodes) > episodes_before
    assert list(episodes["episode"]) == list(range(len(episodes)))
    assert newest_is_the_end_or_a_boundary(run_dir, 1500)
    assert CheckpointManager(run_dir / "checkpoints").steps()[-1] > 900


def test_resume_removes_the_temporary_files_a_killed_run_left(tmp_path):
    run_dir = tmp_path / "run"
    build_trainer(config(steps=900), run_dir, progress=False).run()
    exited = subprocess.Popen([sys.executable, "-c", "pass"])
    exited.wait()  # a dead writer's pid
    left = [run_dir / f".model.pt.tmp-{exited.pid}", run_dir / f".config.json.tmp-{exited.pid}"]
    for path in left:
        path.write_bytes(b"half written")
    resume_trainer(run_dir, progress=False)
    assert not any(path.exists() for path in left)


def test_a_checkpoint_from_before_a_new_setting_resumes_with_its_default():
    current = config()
    saved = json.loads(current.to_json())
    del saved["distributed"]["compress"]  # a setting this checkpoint's version did not have
    assert config_changes(saved, current) == {}
    saved["returns"]["gamma"] = 0.5  # a real change is still refused
    with pytest.raises(RunDirError, match=r"returns\.gamma"):
        config_changes(saved, current)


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
        RunDirError, match=r"config.json changed network.hidden_sizes from \[32\] to \[16\]"
    ):
        resume_trainer(run_dir, progress=False)
    # A checkpoint loaded into a different network names the first parameter that differs.
    state, _ = CheckpointManager(run_dir / "checkpoints").load_latest()
    other = build_trainer(config_from_dict(saved), progress=False)
    with pytest.raises(
        RunDirError, match=r"parameter head.linear.weight has shape \[2, 32\] there but \[2, 16\]"
    ):
        check_compatible(state["extra"]["meta"], other, "checkpoint")


def test_resume_errors_are_one_line(tmp_path, capsys):
    assert main(["train", "--resume", str(tmp_path / "nothing")]) == 2
    assert "not a dqnlib run directory" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path), "--seed", "1"]) == 2
    assert "--resume uses the run's own config" in capsys.readouterr().err


def test_a_resume_retires_the_newer_checkpoints_it_supersedes(tmp_path):
    """A one-env resume from a boundary checkpoint: the newer ones (a bad manifest, named
    in the warning) are gone, so they crowd out none of the resumed run's own."""
    run_dir = tmp_path / "run"
    build_trainer(config(steps=900), run_dir, progress=False).run()
    manager = CheckpointManager(run_dir / "checkpoints")
    newest = manager.steps()[-1]
    stale = run_dir / "checkpoints" / f"ckpt-{newest + 1:012d}.json"
    stale.write_bytes(b"")
    with pytest.warns(UserWarning, match=stale.name):
        trainer, step = resume_trainer(run_dir, total_steps=1500, progress=False)
    assert step == newest and manager.steps()[-1] == newest and not stale.exists()
    trainer.run()
    trainer.close()
    events = pd.read_csv(run_dir / "events.csv")
    assert f"checkpoint {newest + 1} superseded, removed" in set(events["change"])
