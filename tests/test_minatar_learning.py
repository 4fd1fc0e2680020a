"""Learning test: Dueling DDQN with the death partition learns MinAtar SpaceInvaders.

One seeded run of 30,000 env steps through ``dqnlib.builders`` (the CLI's path), preset
``dueling-ddqn-death`` with the fast settings of ``benchmarks/minatar.py --fast``. Its greedy
policy is scored on the game's own score, as is a uniformly random policy, over the same 20
start states, in this test. Measured here (torch 1 thread): greedy 14.7 (std 6.2), random
4.25 (std 3.8), margin 10.5 (3.5x); always firing scores 3.0. The test asks for a margin of
at least 5 and at least twice the random score. It took 2 min 43 s of CPU (one thread; 30k
env steps, 14.5k gradient steps of the small CNN), 20 min of wall time on 2 cores shared by
about ten busy processes.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch
from learning_seeds import seed

from dqnlib import build_trainer
from dqnlib.evaluation import evaluate
from dqnlib.presets import resolve_config

ENV_ID = "MinAtar/SpaceInvaders-v1"
STEPS = 30_000
EPISODES = 20
EVAL_SEED = 123
FAST = [
    "agent.lr=0.001",
    "agent.target_update_period=250",
    "returns.n_step=3",
    "replay.capacity=30000",
    "exploration.eps_steps=10000",
    "exploration.eps_end=0.05",
    "train.learning_starts=1000",
    "train.train_every=2",
    "eval.every_steps=0",
]

pytestmark = [
    pytest.mark.learning,
    pytest.mark.long,  # about 3.5 minutes: the slow tier (pytest -m "soak or long")
    pytest.mark.skipif(
        importlib.util.find_spec("minatar") is None, reason="needs the minatar extra"
    ),
]


def test_dueling_ddqn_with_death_partition_beats_random_on_space_invaders() -> None:
    from dqnlib.wrappers import make_minatar_env

    config = resolve_config(ENV_ID, "dueling-ddqn-death", seed=seed(0), steps=STEPS, overrides=FAST)
    trainer = build_trainer(config, progress=False)  # sets torch to 1 thread (torch_threads)
    trainer.run()
    deaths, episodes = trainer.agent.replay.fill_levels()["death"], trainer.state.episodes
    assert episodes <= deaths <= 3 * episodes  # each death ends up to n = 3 n-step windows

    network = trainer.agent.q_network

    def greedy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return network(torch.as_tensor(obs)).argmax(1).numpy()

    rng = np.random.default_rng(0)

    def uniform(obs: np.ndarray) -> np.ndarray:
        return rng.integers(4, size=len(obs))

    score_env = make_minatar_env(ENV_ID, thesis_reward=False)  # the game's own score
    learned = float(np.mean(evaluate(greedy, score_env, EPISODES, seed=EVAL_SEED)))
    random = float(np.mean(evaluate(uniform, score_env, EPISODES, seed=EVAL_SEED)))
    message = f"greedy {learned:.2f} vs random {random:.2f} (margin {learned - random:.2f})"
    print(message)  # shown with pytest -s
    assert learned >= random + 5.0, message
    assert learned >= 2.0 * random, message
