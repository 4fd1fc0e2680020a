"""MultiDiscrete datasets learn through action branching (the ``td`` and ``cql`` rules,
per-branch targets and penalties), their ``start`` offsets honoured; the offline rules
without a branching form are refused with one line."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

pytest.importorskip("minari")

import space_envs  # noqa: F401  (registers dqnlib-test/Dials-v0)
from learning_seeds import seed

from dqnlib import build_trainer
from dqnlib.config import ConfigError
from dqnlib.offline.record import RawEpisode, write_dataset
from dqnlib.presets.offline import resolve_offline_config


def random_dials(dataset_id: str, episodes: int) -> float:
    """Uniformly random dial settings on ``Dials`` (optimum 4 per episode); the mean return."""
    env = gym.make("dqnlib-test/Dials-v0")
    env.action_space.seed(0)
    played = []
    for i in range(episodes):
        obs, _ = env.reset(seed=i)
        episode = RawEpisode([obs], [], [], [], [])
        for _ in range(4):
            action = env.action_space.sample()
            obs, reward, terminated, truncated, _ = env.step(action)
            episode.observations.append(obs)
            episode.actions.append(action)
            episode.rewards.append(float(reward))
            episode.terminations.append(terminated)
            episode.truncations.append(truncated)
        played.append(episode)
    spaces = env.observation_space, env.action_space
    write_dataset(dataset_id, played, "dqnlib-test/Dials-v0", *spaces, {}, "random dials")
    return float(np.mean([sum(e.rewards) for e in played]))


@pytest.mark.learning
def test_offline_dqn_learns_multidiscrete_actions_from_random_data(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    data_mean = random_dials("test/dials-v0", 150)
    assert data_mean < 1.5
    config = resolve_offline_config(
        "test/dials-v0", "dqnlib-test/Dials-v0", "dqn", seed=seed(0), steps=1000,
        overrides=["network.hidden_sizes=[64]", "agent.lr=1e-3", "eval.every_steps=1000",
                   "eval.episodes=20", "checkpoint.every_steps=0", "returns.gamma=0.5"],
    )  # fmt: skip
    build_trainer(config, tmp_path / "run", progress=False).run()
    final = pd.read_csv(tmp_path / "run" / "eval.csv").mean_return.iloc[-1]
    assert final >= 3.0  # optimum 4.0; the random settings of the data about 1.2


def test_cql_takes_multidiscrete_datasets_and_bc_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    random_dials("test/dials-v0", 20)
    cql = resolve_offline_config(
        "test/dials-v0", "dqnlib-test/Dials-v0", "cql", steps=40,
        overrides=["network.hidden_sizes=[16]", "eval.every_steps=0", "train.log_every_updates=20",
                   "checkpoint.every_steps=0"],
    )  # fmt: skip
    build_trainer(cql, tmp_path / "run", progress=False).run()
    updates = pd.read_csv(tmp_path / "run" / "updates.csv")
    assert updates["update"].tolist() == [20, 40] and (updates.cql_penalty > 0).all()
    bc = resolve_offline_config("test/dials-v0", "dqnlib-test/Dials-v0", "bc", steps=10)
    with pytest.raises(ConfigError, match=r"agent\.rule 'bc' has no branching form"):
        build_trainer(bc, None, progress=False)
