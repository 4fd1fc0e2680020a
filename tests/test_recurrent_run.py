"""An r2d2 run end to end: presets for every env (a user's too), eval.csv, exact resume with
the sequences and states in the checkpoint, and the partial-observation envs."""

import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch
from resume_helpers import assert_resumes_bitwise

from dqnlib import build_trainer
from dqnlib.config import ConfigError
from dqnlib.presets import available_presets, resolve_config
from dqnlib.replay.sequence_replay import SequenceReplay
from dqnlib.rules.sequence import SequenceRule

SMALL = [
    "network.hidden_sizes=[16]",
    "network.recurrent_size=8",
    "train.learning_starts=100",
    "train.batch_size=8",
]


@pytest.mark.parametrize("env_id", ["CartPole-v1", "dqnlib/Recall-v0", "MinAtar/Breakout-v1"])
def test_every_env_lists_the_recurrent_presets(env_id):
    assert {"drqn", "r2d2", "recurrent-rainbow"} <= set(available_presets(env_id))


@pytest.mark.parametrize("preset", ["drqn", "recurrent-rainbow"])
def test_the_other_recurrent_presets_train_end_to_end(preset):
    config = resolve_config("dqnlib/Recall-v0", preset, steps=150, overrides=SMALL)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    assert trainer.agent.num_updates == 51
    assert trainer.config.sequence.initial_state == ("zero" if preset == "drqn" else "stored")


def test_an_r2d2_config_records_the_derived_sequences(tmp_path):
    config = resolve_config("CartPole-v1", "r2d2", steps=200, overrides=SMALL)
    trainer = build_trainer(config, tmp_path / "run", progress=False)
    assert isinstance(trainer.agent.replay, SequenceReplay)
    assert isinstance(trainer.agent.update_rule, SequenceRule)
    recorded = trainer.config.sequence
    assert (recorded.length, recorded.overlap, recorded.burn_in) == (80, 40, 40)
    sequences = math.ceil(trainer.config.replay.capacity / 80)  # capacity counts steps
    assert trainer.agent.replay.storage.capacity == sequences
    keyed = 'replay.partitions=[{"route": "key", "key": "far"}]'
    with pytest.raises(ConfigError, match="not by key"):
        build_trainer(resolve_config("CartPole-v1", "r2d2", overrides=[*SMALL, keyed]))


def test_an_r2d2_run_with_a_failure_partition_trains_on_its_sequences():
    failures = 'replay.partitions=[{"name": "failure", "capacity": 8000, "share": 2}]'
    shorter = [*SMALL, failures, "sequence.length=8"]  # episodes of many sequences
    config = resolve_config("CartPole-v1", "r2d2", steps=250, overrides=shorter)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    levels = trainer.agent.replay.fill_levels()
    assert levels["failure"] == trainer.collector.episodes  # each failed episode's last one
    assert levels["main"] > 0 and trainer.agent.num_updates > 0


def test_an_r2d2_run_writes_eval_csv_and_resumes_bit_for_bit(tmp_path):
    config = resolve_config(
        "dqnlib/Recall-v0", "r2d2", steps=600,
        overrides=[*SMALL, "eval.every_steps=200", "eval.episodes=3",
                   "checkpoint.every_steps=300"],
    )  # fmt: skip
    first = assert_resumes_bitwise(config, tmp_path)
    assert first == 300
    evals = pd.read_csv(tmp_path / "full" / "eval.csv")
    assert evals["step"].tolist() == [200, 400, 600]
    saved = torch.load(
        tmp_path / "full" / "checkpoints" / "ckpt-000000000600.pt", weights_only=False
    )
    assert saved["agent"]["hidden"]["state"].shape == (1, 16)  # LSTM of 8: h and c
    assert len(saved["replay"]["cutter"]["episodes"]) == 1  # the pending steps of the env


def test_a_users_env_trains_with_the_r2d2_preset_from_the_command_line(tmp_path):
    (tmp_path / "my_memory.py").write_text(
        textwrap.dedent(
            """
            import gymnasium as gym
            gym.register("MyRecall-v0", entry_point="dqnlib.envs.memory:RecallEnv",
                         kwargs={"delay": 2}, max_episode_steps=3)
            """
        )
    )
    run = tmp_path / "run"
    command = [
        sys.executable, "-m", "dqnlib", "train", "MyRecall-v0", "--import", "my_memory",
        "--preset", "r2d2", "--steps", "150", "--run-dir", str(run),
        *[arg for o in SMALL for arg in ("--set", o)], "--set", "eval.every_steps=150",
    ]  # fmt: skip
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    config = pd.read_json(run / "config.json", typ="series")
    assert config["network"]["recurrent"] == "lstm"
    assert config["sequence"]["length"] == 3
    assert len(pd.read_csv(run / "eval.csv")) == 1


def test_the_partial_envs_hide_what_they_say():
    full, partial = gym.make("CartPole-v1"), gym.make("dqnlib/CartPoleNoVelocity-v1")
    obs, _ = full.reset(seed=3)
    hidden, _ = partial.reset(seed=3)
    assert np.array_equal(hidden, obs[[0, 2]])
    keep = gym.make("dqnlib/Partial-v0", env="Acrobot-v1", keep=[4, 0])
    assert keep.observation_space.shape == (2,)


def test_a_memoryless_policy_scores_chance_on_the_recall_tasks():
    for env_id in ("dqnlib/Recall-v0", "dqnlib/RecallDelay-v0"):
        env = gym.make(env_id)
        returns, lengths = [], []
        for episode in range(400):
            env.reset(seed=episode)
            done, total, length = False, 0.0, 0
            while not done:
                _, reward, terminated, truncated, _ = env.step(1)  # always answer 1
                total, length, done = total + reward, length + 1, terminated or truncated
            returns.append(total)
            lengths.append(length)
        assert abs(np.mean(returns)) < 0.15
        if env_id.endswith("Delay-v0"):
            assert min(lengths) == 6 and max(lengths) == 31  # delays 5 to 30, then the answer
        else:
            assert set(lengths) == {5}


def test_keep_observation_refuses_what_it_cannot_keep():
    from dqnlib.wrappers import KeepObservation, hide_velocities

    cartpole = gym.make("CartPole-v1")
    assert hide_velocities(cartpole).observation_space.shape == (2,)
    with pytest.raises(ValueError, match=r"in \[0, 4\)"):
        KeepObservation(cartpole, [0, 4])
    with pytest.raises(ValueError, match="distinct"):
        KeepObservation(cartpole, [1, 1])
    with pytest.raises(ValueError, match="1-D Box"):
        KeepObservation(gym.make("FrozenLake-v1"), [0])
    with pytest.raises(ValueError, match="KeepObservation"):
        hide_velocities(gym.make("Pendulum-v1"))


@pytest.mark.parametrize("env_id", ["dqnlib-test/MaskedTrap-v0", "dqnlib-test/MultiSpaces-v0"])
def test_r2d2_takes_masked_actions_and_nested_observations(env_id):
    import space_envs  # noqa: F401 (registers the test envs)

    config = resolve_config(
        env_id, "r2d2", steps=150,
        overrides=[*SMALL, "sequence.length=4", "eval.every_steps=150", "eval.episodes=2"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()  # MaskedTrap raises on a disallowed action: acting honours the mask
    assert trainer.agent.num_updates == 51
    assert isinstance(trainer.agent.replay.sample(2).obs, np.ndarray)
