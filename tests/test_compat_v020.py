"""Run directories written by dqnlib 0.2.0 resume exactly (tests/data/v0.2.0, made by fd094d2).

Made with the 0.2.0 tree (``git archive fd094d2 dqnlib``) on ``PYTHONPATH``: ``dqnlib train
CartPole-v1 --preset dueling-ddqn --steps 1200 --seed 0 --set eval.every_steps=0 --set
early_stop.threshold=null --set network.hidden_sizes=[32,32] --set replay.capacity=2000 --set
train.learning_starts=200 --set checkpoint.every_steps=500 --set checkpoint.keep=2`` (``dist``:
with ``--set distributed.actors=2 --set distributed.backend=sync``), then, on a copy, 0.2.0's
own ``dqnlib train --resume COPY --steps 1600``: its model.pt and episodes.csv are the
``*-resumed-1600-*`` files. 0.3.0 reads 0.2.0's checkpoint layout (the replay schedule's step
in the counters, the collector or the distributed parts at the top) and must continue to the
very networks and episodes 0.2.0 continued to.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest
import torch

from dqnlib import build_trainer
from dqnlib.cli import main
from dqnlib.run.checkpoint import CheckpointManager
from dqnlib.run.resume import load_config

DATA = Path(__file__).parent / "data" / "v0.2.0"


@pytest.mark.parametrize("kind", ["single", "dist"])
def test_a_0_2_0_run_resumes_to_what_0_2_0_continued_to(kind, tmp_path):
    run = tmp_path / kind
    shutil.copytree(DATA / kind, run)
    assert main(["train", "--resume", str(run), "--steps", "1600", "--no-progress"]) == 0
    ours = torch.load(run / "model.pt", weights_only=True)["state_dict"]
    theirs = torch.load(DATA / f"{kind}-resumed-1600-model.pt", weights_only=True)["state_dict"]
    assert list(ours) == list(theirs)
    for name in ours:
        assert torch.equal(ours[name], theirs[name]), name
    episodes = pd.read_csv(run / "episodes.csv").drop(columns="wall_time")
    expected = pd.read_csv(DATA / f"{kind}-resumed-1600-episodes.csv").drop(columns="wall_time")
    pd.testing.assert_frame_equal(episodes, expected)


def test_a_0_2_0_checkpoint_of_the_other_kind_of_run_is_refused():
    """A single-process run's state given to a distributed trainer, and the other way round."""
    states = {}
    for kind in ("single", "dist"):
        state, _ = CheckpointManager(DATA / kind / "checkpoints").load_latest()
        states[kind] = state
    for kind, other, says in (
        ("dist", "single", "a single-process run, not a distributed one"),
        ("single", "dist", "a distributed one, not a single-process run"),
    ):
        config = load_config(DATA / kind)
        trainer = build_trainer(config, progress=False)
        try:
            with pytest.raises(ValueError, match=says):
                trainer.load_state_dict(states[other])
        finally:
            trainer.close()
