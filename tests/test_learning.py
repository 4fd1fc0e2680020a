"""Learning on small budgets with fixed seeds: CartPole is solved; runs are deterministic."""

import numpy as np
import pandas as pd
import pytest
from learning_seeds import seed

from dqnlib import build_trainer
from dqnlib.builders import make_env
from dqnlib.evaluation import evaluate
from dqnlib.presets import resolve_config


@pytest.mark.long
@pytest.mark.learning
def test_default_cartpole_preset_solves_within_50k_steps():
    # The default preset (dueling-ddqn) with its early stop switched to "stop": training ends at
    # the first greedy evaluation >= 475, which must come within 50,000 env steps.
    config = resolve_config("CartPole-v1", None, seed=seed(0), overrides=["early_stop.action=stop"])
    assert config.train.total_steps == 50_000
    trainer = build_trainer(config, progress=False)
    state = trainer.run()
    assert state.step < 50_000, "the preset never reached a greedy evaluation of 475"
    returns = evaluate(trainer.agent.predict, make_env("CartPole-v1"), 20, seed=2024)
    assert np.mean(returns) >= 475, returns


@pytest.mark.long
@pytest.mark.learning
def test_scaled_inputs_solve_cartpole_sooner_than_the_same_preset_unscaled():
    # dueling-ddqn-scaled is dueling-ddqn-fast with input_scale="bounds" (pole angle x 2.39,
    # cart position x 0.21). Each run stops at its first greedy evaluation >= 475 (every 1,000
    # steps) or at 2,000 steps. Up to 3,000 on seeds 0-5, scaled: 5 stopped at 1,000, one ran
    # on; unscaled: none stopped (the preset's median on seeds 10-29: 1,000 against 5,000).
    # Three seeds: scaled takes fewer steps in all, and each scaled run that stopped plays
    # >= 450 on 20 held-out episodes.
    steps = {"bounds": 0, "null": 0}
    for base in (0, 1, 2):
        for scale in steps:
            config = resolve_config(
                "CartPole-v1",
                "dueling-ddqn-scaled",
                seed=seed(base),
                overrides=[
                    "early_stop.action=stop",
                    "train.total_steps=2000",
                    f"network.input_scale={scale}",
                ],
            )
            trainer = build_trainer(config, progress=False)
            stopped = trainer.run().step
            steps[scale] += stopped
            if scale == "bounds" and stopped < 2000:
                returns = evaluate(trainer.agent.predict, make_env("CartPole-v1"), 20, seed=2024)
                assert np.mean(returns) >= 450, returns
    assert steps["bounds"] < steps["null"], steps


@pytest.mark.long
def test_same_seed_and_config_give_identical_episode_logs(tmp_path):
    config = resolve_config(
        "CartPole-v1", "ddqn-failure", seed=11, steps=2500,
        overrides=["eval.every_steps=1000", "eval.episodes=2", "replay.sampler=prioritized"],
    )  # fmt: skip
    frames = []
    for name in ("a", "b"):
        build_trainer(config, tmp_path / name, progress=False).run()
        frames.append(pd.read_csv(tmp_path / name / "episodes.csv").drop(columns="wall_time"))
    pd.testing.assert_frame_equal(frames[0], frames[1])
    assert len(frames[0]) > 20
