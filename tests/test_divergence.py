"""The divergence guard, and non-finite environment output caught at the source."""

import re

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch
from learning_seeds import seed

from dqnlib import build_trainer
from dqnlib.collector import NonFiniteError
from dqnlib.model_io import load_model
from dqnlib.presets import resolve_config
from dqnlib.run.outputs import finish_run
from dqnlib.training.divergence import DivergenceGuard, q_bound


def diverging(action, tmp_path=None):
    # Adam at lr 3 without gradient clipping blows up within a few updates.
    return resolve_config(
        "CartPole-v1",
        "dqn",
        seed=seed(0),
        steps=3000,
        overrides=[
            "agent.lr=3.0",
            "agent.grad_clip_norm=null",
            "agent.target_update_period=1",
            "train.learning_starts=64",
            "train.log_every_updates=10",
            "eval.every_steps=0",
            "early_stop.threshold=null",
            f"divergence.action={action}",
            "divergence.patience=2",
            "divergence.max_rollbacks=2",
            "checkpoint.every_steps=0",
        ],
    )


def test_bound_is_margin_times_rmax_over_one_minus_gamma():
    assert q_bound(1.0, 0.99, 2.0) == pytest.approx(200.0)
    assert q_bound(1.0, 1.0, 2.0) == float("inf")


@pytest.mark.learning
def test_a_diverging_config_is_stopped_with_a_clear_reason(tmp_path):
    trainer = build_trainer(diverging("stop"), tmp_path, progress=False)
    state = trainer.run()
    assert state.stop and state.step < 3000
    assert state.stop_reason.startswith("divergence at env step")
    assert "above the bound" in state.stop_reason or "non-finite" in state.stop_reason
    events = pd.read_csv(tmp_path / "events.csv")
    assert len(events) == 1
    assert re.fullmatch(r"stopped; networks of update \d+ restored", events["action"][0])


@pytest.mark.learning
def test_rollback_lowers_the_learning_rate_and_continues(tmp_path):
    trainer = build_trainer(diverging("rollback"), tmp_path, progress=False)
    guard = next(cb for cb in trainer.callbacks if isinstance(cb, DivergenceGuard))
    trainer.run()
    assert guard.rollbacks >= 1
    assert guard.events[0]["action"] == "rolled back, lr -> 1.5"
    lrs = pd.read_csv(tmp_path / "updates.csv")["learning_rate"]
    assert lrs.iloc[0] == 3.0 and lrs.min() <= 1.5
    assert trainer.agent.optimizer.param_groups[0]["lr"] == pytest.approx(
        3.0 * 0.5**guard.rollbacks
    )


@pytest.mark.learning
def test_a_healthy_run_is_never_flagged():
    config = resolve_config(
        "CartPole-v1", "ddqn", seed=seed(0), steps=2000,
        overrides=["eval.every_steps=0", "early_stop.threshold=null", "train.log_every_updates=10"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    guard = next(cb for cb in trainer.callbacks if isinstance(cb, DivergenceGuard))
    state = trainer.run()
    assert state.step == 2000 and guard.events == [] and state.stop_reason is None


class NaNAt(gym.Wrapper):
    """Returns a NaN reward (or observation) at the given step of every episode."""

    def __init__(self, env, at, field):
        super().__init__(env)
        self.at, self.field, self.t = at, field, 0

    def reset(self, **kwargs):
        self.t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        if self.t == self.at:
            if self.field == "reward":
                reward = float("nan")
            else:
                obs = np.full_like(obs, np.inf)
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("field", ["reward", "observation"])
def test_nonfinite_env_output_is_named_at_the_source(field):
    gym.register(f"NaN{field}-v0", lambda: NaNAt(gym.make("CartPole-v1"), 5, field))
    config = resolve_config(f"NaN{field}-v0", "dqn", steps=100, overrides=["eval.every_steps=0"])
    with pytest.raises(NonFiniteError, match=rf"non-finite {field} at env step 4"):
        build_trainer(config, progress=False).run()


def test_nonfinite_transitions_can_be_dropped_and_counted(tmp_path):
    gym.register("NaNdrop-v0", lambda: NaNAt(gym.make("CartPole-v1"), 5, "reward"))
    config = resolve_config(
        "NaNdrop-v0", "dqn", steps=600,
        overrides=["eval.every_steps=0", "train.nonfinite=drop", "returns.n_step=3"],
    )  # fmt: skip
    trainer = build_trainer(config, tmp_path, progress=False)
    state = trainer.run()
    episodes = pd.read_csv(tmp_path / "episodes.csv")
    assert state.dropped == len(episodes) or state.dropped == len(episodes) + 1
    assert (episodes["length"] == 4).all()  # each episode is cut where the NaN came
    batch = trainer.agent.replay.sample(256)
    assert np.isfinite(batch.reward).all() and np.isfinite(batch.next_obs).all()


def _short_run(tmp_path, action):
    config = resolve_config(
        "CartPole-v1", "dqn", seed=seed(0), steps=300,
        overrides=["eval.every_steps=0", "early_stop.threshold=null",
                   "train.learning_starts=100", f"divergence.action={action}"],
    )  # fmt: skip
    trainer = build_trainer(config, tmp_path, progress=False)
    trainer.run()
    return trainer


def test_model_pt_is_never_replaced_by_a_nonfinite_network(tmp_path):
    trainer = _short_run(tmp_path, "off")  # no guard: nothing else catches it
    written = (tmp_path / "model.pt").read_bytes()
    with torch.no_grad():
        next(trainer.agent.q_network.parameters()).fill_(float("nan"))
    with pytest.warns(UserWarning, match="model.pt not written: the final networks hold non-f"):
        summary = finish_run(trainer, tmp_path)
    assert (tmp_path / "model.pt").read_bytes() == written and "model.pt" in summary["files"]


def test_a_run_ending_over_the_bound_writes_the_healthy_snapshot(tmp_path):
    trainer = _short_run(tmp_path, "stop")
    guard = next(cb for cb in trainer.callbacks if isinstance(cb, DivergenceGuard))
    guard._good, guard.over_bound = trainer.agent.snapshot(), 1  # one check over, not stopped
    with torch.no_grad():
        for p in trainer.agent.q_network.parameters():
            p.add_(1.0)
    own = {k: v.clone() for k, v in trainer.agent.q_network.state_dict().items()}
    summary = finish_run(trainer, tmp_path)
    saved = load_model(tmp_path / "model.pt")[0].state_dict()
    healthy = guard._good["q_network"]
    assert all(torch.equal(saved[k], healthy[k]) for k in healthy)
    assert summary["healthy_update"] == guard._good["num_updates"]
    now = trainer.agent.q_network.state_dict()  # the agent (and a resume) keeps its own
    assert all(torch.equal(now[k], own[k]) for k in own)
