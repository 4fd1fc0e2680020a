"""R2D2 on the synchronous distributed backend: actors carry their states and ship one-step
transitions with them, each shard cuts every (actor, env) stream into sequences, the learner
is unchanged."""

import gymnasium as gym
import numpy as np
import pytest
from learning_seeds import seed

from dqnlib import build_trainer
from dqnlib.evaluation import evaluate
from dqnlib.presets import resolve_config
from dqnlib.replay.sequence_replay import SequenceReplay

DISTRIBUTED = [
    "network.hidden_sizes=[32]",
    "network.recurrent_size=16",
    "train.learning_starts=200",
    "train.batch_size=16",
    "exploration.eps_steps=400",
    "eval.every_steps=0",
    "checkpoint.every_steps=0",
    "distributed.actors=2",
    "distributed.envs_per_actor=2",
    "distributed.send_block=20",
    "distributed.replay_ratio=0.5",
]


def test_the_shards_cut_each_actor_streams_into_sequences():
    config = resolve_config(
        "dqnlib/Recall-v0", "r2d2", seed=0, steps=220,
        overrides=[*DISTRIBUTED, "distributed.shards=2"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    replays = [shard.replay for shard in trainer.source.run.shards]
    assert len(replays) == 2 and all(isinstance(r, SequenceReplay) for r in replays)
    assert all(len(r) > 0 for r in replays)
    batch = replays[0].sample(4)
    assert np.all(batch.state[:, :16] == 0)  # whole episodes start from the zero state
    assert trainer.agent.num_updates > 0


@pytest.mark.learning
def test_r2d2_learns_the_recall_task_from_two_actors():
    config = resolve_config("dqnlib/Recall-v0", "r2d2", seed=seed(0), steps=1200,
                            overrides=DISTRIBUTED)  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    agent = trainer.agent
    returns = evaluate(agent.predict, gym.make("dqnlib/Recall-v0"), 100, 7, agent.reset_predict)
    assert np.mean(returns) >= 0.8
