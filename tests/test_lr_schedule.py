"""The learning-rate decay (agent.lr_end, agent.lr_steps): linear by env step, scaled by the
divergence guard's rollbacks, recorded in config.json and resumed exactly."""

import pytest
import torch
from resume_helpers import assert_resumes_bitwise

from dqnlib import build_trainer
from dqnlib.agents import DQNAgent
from dqnlib.presets import resolve_config
from dqnlib.schedules import Linear
from dqnlib.training.callbacks import Callback

QUICK = ["network.hidden_sizes=[16]", "eval.every_steps=0", "early_stop.threshold=null",
         "checkpoint.every_steps=0", "train.learning_starts=100", "agent.lr=0.001"]  # fmt: skip


class RecordRate(Callback):
    """The optimizer's learning rate after each step's learning, by env step."""

    def __init__(self) -> None:
        self.rates: dict[int, float] = {}

    def on_step(self, trainer) -> None:
        self.rates[trainer.state.step] = trainer.agent.learning_rate


def test_the_rate_decays_linearly_by_env_step_then_stays_at_lr_end():
    """lr 1e-3 -> 2e-4 over 1,000 env steps: 1e-3 - 8e-7 * step, then 2e-4 (every step)."""
    decay = ["agent.lr_end=0.0002", "agent.lr_steps=1000"]
    config = resolve_config("CartPole-v1", "dqn", seed=0, steps=1_300, overrides=[*QUICK, *decay])
    record = RecordRate()
    trainer = build_trainer(config, callbacks=[record], progress=False)
    trainer.run()
    assert record.rates[100] == pytest.approx(1e-3 - 8e-7 * 100)
    assert record.rates[500] == pytest.approx(6e-4)
    for step in range(100, 1_001):
        assert record.rates[step] == pytest.approx(1e-3 - 8e-7 * step)
    assert all(record.rates[step] == pytest.approx(2e-4) for step in range(1_000, 1_301))


def test_without_lr_steps_the_decay_spans_the_run_and_the_record_says_so():
    config = resolve_config("CartPole-v1", "dqn", seed=0, steps=600,
                            overrides=[*QUICK, "agent.lr_end=0"])  # fmt: skip
    record = RecordRate()
    trainer = build_trainer(config, callbacks=[record], progress=False)
    trainer.run()
    assert trainer.config.agent.lr_steps == 600  # config.json names the decay that ran
    assert record.rates[300] == pytest.approx(5e-4)
    assert record.rates[600] == 0.0


def test_without_lr_end_the_rate_is_constant():
    config = resolve_config("CartPole-v1", "dqn", seed=0, steps=400, overrides=QUICK)
    record = RecordRate()
    trainer = build_trainer(config, callbacks=[record], progress=False)
    trainer.run()
    assert set(record.rates.values()) == {1e-3}
    assert trainer.config.agent.lr_steps is None


def test_a_new_base_rate_keeps_the_schedule_factor():
    """The guard's rollback sets a lower base rate: the decay goes on scaling it."""
    net = torch.nn.Linear(2, 2)
    agent = DQNAgent(net, 2, optimizer=torch.optim.Adam(net.parameters(), lr=0.01))
    agent.lr_schedule = Linear(1.0, 0.5, 100)
    agent.schedule_learning_rate(50)
    assert agent.learning_rate == pytest.approx(0.01 * 0.75)
    agent.set_learning_rate(0.004)
    assert agent.base_learning_rate == 0.004
    assert agent.learning_rate == pytest.approx(0.004 * 0.75)
    state = agent.state_dict()
    other_net = torch.nn.Linear(2, 2)
    other = DQNAgent(other_net, 2, optimizer=torch.optim.Adam(other_net.parameters(), lr=0.01))
    other.lr_schedule = Linear(1.0, 0.5, 100)
    other.load_state_dict(state)
    assert other.base_learning_rate == 0.004
    other.schedule_learning_rate(100)
    assert other.learning_rate == pytest.approx(0.002)


def test_a_decaying_rate_resumes_bitwise(tmp_path):
    config = resolve_config(
        "CartPole-v1", "pqn", seed=3, steps=2_100,
        overrides=["network.hidden_sizes=[32]", "eval.every_steps=600", "eval.episodes=2",
                   "early_stop.threshold=null", "checkpoint.every_steps=700",
                   "checkpoint.keep=5", "train.log_every_updates=20", "train.num_envs=1",
                   "learner.args.length=50", "agent.lr_end=0"],
    )  # fmt: skip
    assert 700 <= assert_resumes_bitwise(config, tmp_path) < 1400


def test_extending_a_run_past_its_decay_warns_and_a_longer_decay_resumes(tmp_path):
    """The decay ran to 0 by step 400; --steps 800 would keep it at 0: a warning says so,
    and lr_steps 800 in config.json stretches it (the rate at step 600: 1e-3 * 0.25)."""
    import json
    import warnings

    from dqnlib.run.resume import resume_trainer

    config = resolve_config("CartPole-v1", "dqn", seed=0, steps=400,
                            overrides=[*QUICK, "agent.lr_end=0", "checkpoint.every_steps=200",
                                       "checkpoint.keep=3"])  # fmt: skip
    build_trainer(config, tmp_path, progress=False).run()
    with pytest.warns(UserWarning, match=r"decays to agent.lr_end 0 by env step 400 .* 800"):
        resume_trainer(tmp_path, total_steps=800, progress=False)
    saved = json.loads((tmp_path / "config.json").read_text())
    saved["agent"]["lr_steps"] = 800
    (tmp_path / "config.json").write_text(json.dumps(saved))
    record = RecordRate()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        trainer, _ = resume_trainer(tmp_path, total_steps=800, progress=False)
    trainer.callbacks.append(record)
    trainer.run()
    assert record.rates[600] == pytest.approx(1e-3 * 0.25)
