"""One trainer over a source: a loop setting acts the same over a collector as over a
sync-backend distributed run, and both are the one ``Trainer``."""

from __future__ import annotations

import pandas as pd
import pytest

import dqnlib
from dqnlib import build_trainer
from dqnlib.training.trainer import Trainer

STEPS, STARTS, EVERY, LOG_EVERY = 1_500, 300, 4, 7


def _run(tmp_path, actors: int):
    config = dqnlib.resolve_config(
        "CartPole-v1", "dueling-ddqn", seed=0, steps=STEPS,
        overrides=["eval.every_steps=0", "early_stop.threshold=null", "checkpoint.every_steps=0",
                   f"train.log_every_updates={LOG_EVERY}", f"train.train_every={EVERY}",
                   f"train.learning_starts={STARTS}", f"distributed.actors={actors}",
                   "distributed.backend=sync"],
    )  # fmt: skip
    run_dir = tmp_path / f"actors{actors}"
    trainer = build_trainer(config, run_dir=run_dir, progress=False)
    try:
        state = trainer.run()
    finally:
        trainer.close()
    return trainer, state, pd.read_csv(run_dir / "updates.csv")


@pytest.mark.parametrize("actors", [0, 2])
def test_train_every_and_log_every_act_alike_over_a_collector_and_a_distributed_run(
    tmp_path, actors
):
    trainer, state, updates = _run(tmp_path, actors)
    assert type(trainer) is Trainer
    assert trainer.source.learns == (actors > 0)
    # one update per train.train_every env steps from learning_starts on (the distributed
    # run's rate control keeps the same ratio within a round's block of steps)
    due = (state.step - STARTS) // EVERY + 1
    assert abs(trainer.agent.num_updates - due) <= 2
    # every log_every-th update is logged, numbered as the learner counted it
    assert list(updates["update"]) == list(
        range(LOG_EVERY, trainer.agent.num_updates + 1, LOG_EVERY)
    )
    assert updates["step"].is_monotonic_increasing and updates["step"].min() >= STARTS


def test_a_trainer_refuses_a_source_without_the_source_methods():
    with pytest.raises(TypeError, match="lacks the Source methods"):
        Trainer(None, object(), dqnlib.config.TrainConfig())
