"""R2D2 learns a task that needs memory and a feed-forward DQN on the same budget cannot.

``dqnlib/Recall-v0`` shows a bit at step 0 and asks for it at step 4; nothing observed at
the query tells the bit, so any memoryless policy scores 0 in expectation (each greedy
episode +1 or -1, the mean of 100 within about 0.1 of 0). The budget: 700 env steps (140
episodes), about 250 updates of 16 sequences, small networks for both agents. R2D2 scored
1.0 on seeds 0-7 in that budget; the levels leave room on both sides.
"""

import gymnasium as gym
import numpy as np
import pytest
from learning_seeds import seed

from dqnlib import build_trainer
from dqnlib.evaluation import evaluate, greedy_policy
from dqnlib.model_io import load_model
from dqnlib.presets import resolve_config

SMALL = [
    "network.hidden_sizes=[32]",
    "network.recurrent_size=16",
    "train.learning_starts=200",
    "train.train_every=2",
    "train.batch_size=16",
    "exploration.eps_steps=400",
    "eval.every_steps=0",
    "checkpoint.every_steps=0",
]


def greedy_mean(preset: str, run_seed: int, run_dir) -> float:
    """Train; the mean of 100 greedy episodes, played by the agent and by model.pt."""
    config = resolve_config("dqnlib/Recall-v0", preset, seed=run_seed, steps=700, overrides=SMALL)
    trainer = build_trainer(config, run_dir, progress=False)
    trainer.run()
    agent = trainer.agent
    played = evaluate(agent.predict, gym.make("dqnlib/Recall-v0"), 100, 7, agent.reset_predict)
    saved = greedy_policy(load_model(run_dir / "model.pt")[0])  # `dqnlib eval`'s policy
    assert evaluate(saved, gym.make("dqnlib/Recall-v0"), 100, seed=7) == played
    return float(np.mean(played))


@pytest.mark.learning
@pytest.mark.parametrize("base", [0, 1, 2])
def test_r2d2_recalls_the_bit_and_a_feed_forward_dqn_cannot(base, tmp_path):
    recurrent = greedy_mean("r2d2", seed(base), tmp_path / "r2d2")
    feed_forward = greedy_mean("dqn", seed(base), tmp_path / "dqn")
    assert recurrent >= 0.8, recurrent
    assert feed_forward <= 0.5, feed_forward


DELAY = [
    "network.hidden_sizes=[64]",
    "network.recurrent_size=64",
    "train.train_every=2",
    "train.batch_size=32",
    "eval.every_steps=0",
    "checkpoint.every_steps=0",
]


@pytest.mark.long  # two to four minutes a seed on 2 shared cores
@pytest.mark.learning
@pytest.mark.parametrize("base", [0, 1])
def test_r2d2_recalls_the_bit_after_a_random_delay_of_5_to_30_steps(base):
    """``dqnlib/RecallDelay-v0``: 6,000 env steps (about 350 episodes, 2,500 updates of 32
    sequences); R2D2 scored 1.0 on seeds 0-4 there (2 of 3 already at 2,500 steps)."""
    means = {}
    for preset in ("r2d2", "dqn"):
        config = resolve_config(
            "dqnlib/RecallDelay-v0", preset, seed=seed(base), steps=6000, overrides=DELAY
        )
        trainer = build_trainer(config, progress=False)
        trainer.run()
        agent, env = trainer.agent, gym.make("dqnlib/RecallDelay-v0")
        means[preset] = np.mean(evaluate(agent.predict, env, 100, 7, agent.reset_predict))
    assert means["r2d2"] >= 0.8, means
    assert means["dqn"] <= 0.5, means
