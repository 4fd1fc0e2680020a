"""Evaluation while learning is frozen: intervals that double, the record, the resume."""

import pandas as pd
import pytest
from resume_helpers import assert_resumes_bitwise

from dqnlib import build_trainer
from dqnlib.config import ConfigError
from dqnlib.presets import resolve_config

# Any greedy CartPole episode returns >= 1: the first evaluation (step 100) freezes learning.
FREEZE_AT_FIRST_EVAL = [
    "eval.every_steps=100", "eval.episodes=1", "early_stop.threshold=1",
    "early_stop.times_in_a_row=1", 'early_stop.source="eval"', 'early_stop.action="freeze"',
    "train.learning_starts=50", "replay.capacity=2000", "network.hidden_sizes=[16]",
]  # fmt: skip


def _eval_steps(tmp_path, *extra, steps=2000):
    config = resolve_config("CartPole-v1", "dqn", seed=0, steps=steps,
                            overrides=[*FREEZE_AT_FIRST_EVAL, *extra])  # fmt: skip
    trainer = build_trainer(config, tmp_path, progress=False)
    trainer.run()
    return list(pd.read_csv(tmp_path / "eval.csv")["step"]), trainer


def test_a_frozen_policy_is_evaluated_at_doubling_intervals(tmp_path):
    steps, trainer = _eval_steps(tmp_path / "default")
    # intervals 200, 400, 800 after the freeze, then the final policy at the last step
    assert steps == [100, 300, 700, 1500, 2000]
    assert not trainer.state.learning
    events = pd.read_csv(tmp_path / "default" / "events.csv")
    assert list(events["kind"]) == ["early_stop"] and list(events["step"]) == [100]
    every, _ = _eval_steps(tmp_path / "every", "eval.frozen_backoff=1")
    assert every == list(range(100, 2001, 100))  # 0.2.0's schedule, on request
    triple, _ = _eval_steps(tmp_path / "triple", "eval.frozen_backoff=3")
    assert triple == [100, 400, 1300, 2000]  # 300, then 900, then the last step


def test_intervals_stay_on_multiples_of_every_steps_with_vector_envs(tmp_path):
    steps, _ = _eval_steps(tmp_path, "train.num_envs=3", "eval.frozen_backoff=1.5")
    # 3 envs: steps 102, 201, 300, ... cross the multiples; after the freeze the waits are
    # 150 -> 200, 225 -> 300, 337.5 -> 400, 506 -> 600 env steps, rounded up to hundreds;
    # then the last step (3 envs: 2,001).
    assert steps == [102, 300, 600, 1002, 1602, 2001]


def test_a_huge_backoff_means_one_evaluation_after_the_freeze(tmp_path):
    steps, _ = _eval_steps(tmp_path, "eval.frozen_backoff=1e308")
    assert steps == [100, 2000]  # the next interval is beyond any run (no overflow): the end


def test_backoff_below_one_is_refused():
    with pytest.raises(ConfigError, match=r"eval\.frozen_backoff"):
        resolve_config("CartPole-v1", None, overrides=["eval.frozen_backoff=0.5"])


def test_a_run_resumed_in_the_backoff_evaluates_where_the_uninterrupted_one_did(tmp_path):
    extra = ["checkpoint.every_steps=800", "checkpoint.keep=5", "train.log_every_updates=10"]
    config = resolve_config("CartPole-v1", "dqn", seed=1, steps=3000,
                            overrides=[*FREEZE_AT_FIRST_EVAL, *extra])  # fmt: skip
    assert assert_resumes_bitwise(config, tmp_path) >= 800
    assert list(pd.read_csv(tmp_path / "full" / "eval.csv")["step"]) == [100, 300, 700, 1500, 3000]
