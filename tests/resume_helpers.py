"""Shared by the resume tests: cut a finished run back to its first checkpoint, resume it,
and compare with the uninterrupted run."""

import shutil

import pandas as pd
import torch

from dqnlib.run.checkpoint import CheckpointManager
from dqnlib.run.resume import resume_trainer


def comparable(run_dir, table):
    frame = pd.read_csv(run_dir / f"{table}.csv")
    return frame.drop(columns=[c for c in ("wall_time", "train_seconds") if c in frame])


def keep_only_the_first_checkpoint(full, part):
    """Copy run ``full`` to ``part`` with every checkpoint but the first removed; its step."""
    shutil.copytree(full, part)
    manager = CheckpointManager(part / "checkpoints")
    first, *later = manager.steps()
    for step in later:
        (part / "checkpoints" / f"ckpt-{step:012d}.pt").unlink()
        (part / "checkpoints" / f"ckpt-{step:012d}.json").unlink()
    return first


def assert_resume_reproduces(full, part, final_weights, first):
    """Resume ``part`` (from checkpoint ``first``) to the end: the same weights, bit for bit,
    and the same episodes, evaluations and updates as ``full``."""
    resumed, at = resume_trainer(part, progress=False)
    assert at == first
    resumed.run()
    for name, value in resumed.agent.q_network.state_dict().items():
        assert torch.equal(value, final_weights[name]), name
    for table in ("episodes", "eval", "updates"):
        pd.testing.assert_frame_equal(comparable(part, table), comparable(full, table))


def assert_resumes_bitwise(config, tmp_path):
    """Train ``config`` in ``tmp_path/full``, resume a copy cut back to its first checkpoint
    in ``tmp_path/part`` and check it ends the same, bit for bit; return that checkpoint's
    step."""
    from dqnlib import build_trainer

    full = tmp_path / "full"
    trainer = build_trainer(config, full, progress=False)
    trainer.run()
    final = {k: v.clone() for k, v in trainer.agent.q_network.state_dict().items()}
    part = tmp_path / "part"
    first = keep_only_the_first_checkpoint(full, part)
    assert_resume_reproduces(full, part, final, first)
    return first
