"""The training loop: learning schedule, truncation, vector envs, callbacks, CSV logs."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from dqnlib import build_trainer
from dqnlib.config import config_from_dict
from dqnlib.training.callbacks import Callback, EarlyStopping, EvalCallback


def tiny_config(**train):
    return config_from_dict(
        {
            "env_id": "CartPole-v1",
            "network": {"hidden_sizes": [16]},
            "replay": {"capacity": 2000},
            "train": {"total_steps": 300, "learning_starts": 100, "batch_size": 8, **train},
            "eval": {"every_steps": 0},
        }
    )


@pytest.mark.parametrize(
    ("train_every", "gradient_steps", "expected"),
    [(1, 1, 201), (4, 2, 102), (50, 3, 15)],
)
def test_updates_start_at_learning_starts_and_follow_the_period(
    train_every, gradient_steps, expected
):
    # Update phases at env steps 100, 100 + k, 100 + 2k, ... <= 300.
    config = tiny_config(train_every=train_every, gradient_steps=gradient_steps)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    assert trainer.state.step == 300
    assert trainer.agent.num_updates == expected


class Recorder(Callback):
    def __init__(self):
        self.episodes, self.steps, self.started, self.ended = [], [], 0, 0

    def on_training_start(self, trainer):
        self.started += 1

    def on_step(self, trainer):
        self.steps.append(trainer.state.step)

    def on_episode_end(self, trainer, episode):
        self.episodes.append(episode)

    def on_training_end(self, trainer):
        self.ended += 1


def test_truncated_episodes_are_bootstrapped_from_their_final_observation():
    gym.register(
        "ShortCartPole-v0", "gymnasium.envs.classic_control:CartPoleEnv", max_episode_steps=5
    )
    config = tiny_config(total_steps=20, learning_starts=1000)
    config.env_id = "ShortCartPole-v0"
    config.returns.n_step = 1
    recorder = Recorder()
    trainer = build_trainer(config, callbacks=[recorder], progress=False)
    trainer.run()
    # The reset step after each episode is not a transition: 20 transitions, 4 episodes of 5.
    assert [e.length for e in recorder.episodes] == [5, 5, 5, 5]
    assert recorder.started == recorder.ended == 1
    batch = trainer.agent.replay.sample(20)
    # Truncation never zeroes the discount; CartPole does not terminate within 5 steps.
    np.testing.assert_allclose(batch.discount, 0.99, rtol=1e-6)
    # Every stored next_obs continues its obs (CartPole moves a little per step): no reset obs.
    assert np.abs(batch.next_obs - batch.obs).max() < 0.5


def test_vector_envs_log_every_episode_once(tmp_path):
    config = tiny_config(total_steps=600, num_envs=3)
    trainer = build_trainer(config, tmp_path, progress=False)
    trainer.run()
    episodes = pd.read_csv(tmp_path / "episodes.csv")
    assert list(episodes["episode"]) == list(range(len(episodes)))
    assert episodes["step"].is_monotonic_increasing
    columns = {"episode", "step", "episode_return", "length", "epsilon", "wall_time"}
    assert set(episodes.columns) >= columns
    assert (episodes["episode_return"] == episodes["length"]).all()  # CartPole: +1 per step
    updates = pd.read_csv(tmp_path / "updates.csv")
    assert set(updates.columns) >= {"loss", "q_mean_abs", "q_max_abs", "td_error_mean_abs"}
    assert (tmp_path / "config.json").is_file()


def test_eval_callback_fires_at_every_multiple():
    config = tiny_config(total_steps=250, num_envs=2)
    evals = EvalCallback(lambda: gym.make("CartPole-v1"), every_steps=100, episodes=2)
    build_trainer(config, callbacks=[evals], progress=False).run()
    assert [r.step for r in evals.history] == [100, 200, 250]  # and the final policy


def test_early_stopping_stop_ends_the_run():
    config = tiny_config(total_steps=5000, learning_starts=5000)
    stopper = EarlyStopping(threshold=1, times_in_a_row=3, source="train", action="stop")
    recorder = Recorder()
    trainer = build_trainer(config, callbacks=[stopper, recorder], progress=False)
    trainer.run()
    assert len(recorder.episodes) == 3 and trainer.state.step < 5000
    assert stopper.triggered_at == trainer.state.step


def test_early_stopping_freeze_keeps_acting_without_learning():
    config = tiny_config(total_steps=600, learning_starts=10)
    stopper = EarlyStopping(threshold=1, times_in_a_row=2, source="train", action="freeze")
    trainer = build_trainer(config, callbacks=[stopper], progress=False)
    trainer.run()
    assert trainer.state.step == 600 and not trainer.state.learning
    # Updates ran at env steps 10 .. triggered_at - 1 (the triggering step learns no more).
    assert trainer.agent.num_updates == stopper.triggered_at - 10


def test_a_streak_is_broken_by_a_low_score():
    config = tiny_config(total_steps=400, learning_starts=400)
    stopper = EarlyStopping(threshold=30, times_in_a_row=50, source="train", action="stop")
    recorder = Recorder()
    build_trainer(config, callbacks=[stopper, recorder], progress=False).run()
    returns = [e.episode_return for e in recorder.episodes]
    streak = 0
    for r in returns:
        streak = streak + 1 if r >= 30 else 0
    assert stopper.streak == streak and stopper.triggered_at is None
