"""Minari datasets in and out: a round trip (write -> load) keeps every field, the episode
boundaries and the spaces (Box, Dict and Discrete observations; Discrete and MultiDiscrete
actions); the transitions given to the replay honour terminations and truncations; unusable
datasets are refused with one line (the CLI: exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import h5py
import numpy as np
import pytest

pytest.importorskip("minari")

from dqnlib.offline.dataset import (
    DatasetError,
    check_env_spaces,
    fill_replay,
    load_dataset,
)
from dqnlib.offline.record import RawEpisode, write_dataset
from dqnlib.replay import ReplayBuffer
from dqnlib.spaces import observation_layout


@pytest.fixture(autouse=True)
def _datasets_here(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))


def episodes_of(observation_space, action_space, lengths, ends, seed=0):
    """Random episodes; ``ends[i]`` is "term", "trunc" or "none" (cut without either)."""
    observation_space.seed(seed)
    action_space.seed(seed + 1)
    out = []
    for i, (length, end) in enumerate(zip(lengths, ends, strict=True)):
        last = [t == length - 1 for t in range(length)]
        out.append(
            RawEpisode(
                [observation_space.sample() for _ in range(length + 1)],
                [action_space.sample() for _ in range(length)],
                [float(i + 0.5 * t) for t in range(length)],
                [end == "term" and x for x in last],
                [end == "trunc" and x for x in last],
            )
        )
    return out


SPACES = {
    "box-discrete": (gym.spaces.Box(-1.0, 1.0, (3,), np.float32), gym.spaces.Discrete(4)),
    "dict-discrete": (
        gym.spaces.Dict(
            {"pos": gym.spaces.Box(0.0, 1.0, (2,), np.float32), "mode": gym.spaces.Discrete(3)}
        ),
        gym.spaces.Discrete(2, start=1),
    ),
    "discrete-multidiscrete": (gym.spaces.Discrete(5), gym.spaces.MultiDiscrete([2, 3])),
}


@pytest.mark.parametrize("kind", sorted(SPACES))
def test_round_trip_keeps_every_field_boundary_and_space(kind):
    obs_space, act_space = SPACES[kind]
    written = episodes_of(obs_space, act_space, [4, 1, 3], ["term", "trunc", "none"])
    write_dataset("test/trip-v0", written, None, obs_space, act_space, {"run": "x"}, "d")
    data = load_dataset("test/trip-v0")
    assert data.observation_space == obs_space and data.action_space == act_space
    assert data.env_id is None and data.provenance == {"run": "x"}
    assert [len(e) for e in data.episodes] == [4, 1, 3] and data.transitions == 8
    layout = observation_layout(obs_space)
    start = np.asarray(getattr(act_space, "start", 0))
    for mine, theirs in zip(written, data.episodes, strict=True):
        expected_obs = np.concatenate([layout.encode_one(o) for o in mine.observations])
        assert theirs.observations.tobytes() == expected_obs.tobytes()
        assert np.array_equal(theirs.actions, np.asarray(mine.actions) - start)
        assert theirs.rewards.tolist() == mine.rewards
        assert theirs.terminations.tolist() == mine.terminations
        assert theirs.truncations.tolist() == mine.truncations
    assert data.returns().tolist() == [sum(e.rewards) for e in written]


def test_transitions_honour_terminations_and_truncations():
    obs_space, act_space = gym.spaces.Box(-9.0, 9.0, (1,), np.float32), gym.spaces.Discrete(2)
    episodes = [
        RawEpisode([[0.0], [1.0], [2.0]], [0, 1], [1.0, 2.0], [False, True], [False, False]),
        RawEpisode([[5.0], [6.0]], [1], [3.0], [False], [True]),
        RawEpisode([[7.0], [8.0]], [0], [4.0], [False], [False]),  # cut: bootstraps too
    ]
    write_dataset("test/ends-v0", episodes, None, obs_space, act_space, {}, "d")
    data = load_dataset("test/ends-v0")
    for n_step, expected in (
        # (obs, action, reward, discount, next_obs) per transition, gamma 0.5
        (1, [(0, 0, 1.0, 0.5, 1), (1, 1, 2.0, 0.0, 2), (5, 1, 3.0, 0.5, 6), (7, 0, 4.0, 0.5, 8)]),
        (2, [(0, 0, 2.0, 0.0, 2), (1, 1, 2.0, 0.0, 2), (5, 1, 3.0, 0.5, 6), (7, 0, 4.0, 0.5, 8)]),
    ):
        replay = ReplayBuffer(10, (1,), np.float32)
        assert fill_replay(data, replay, n_step=n_step, gamma=0.5) == 4
        batch = replay.sample(64)
        seen = {
            (float(o[0]), int(a), float(r), float(d), float(n[0]))
            for o, a, r, d, n in zip(
                batch.obs, batch.action, batch.reward, batch.discount, batch.next_obs, strict=True
            )
        }
        assert seen == {tuple(float(x) if i != 1 else x for i, x in enumerate(t)) for t in expected}


def test_spaces_that_disagree_with_the_env_are_refused():
    obs_space, act_space = SPACES["box-discrete"]
    write_dataset("test/spaces-v0", episodes_of(obs_space, act_space, [2], ["term"]), None,
                  obs_space, act_space, {}, "d")  # fmt: skip
    data = load_dataset("test/spaces-v0")
    check_env_spaces(data, obs_space, act_space)
    with pytest.raises(DatasetError, match="action space Discrete\\(4\\) but the env has"):
        check_env_spaces(data, obs_space, gym.spaces.Discrete(3))
    with pytest.raises(DatasetError, match="observation space"):
        check_env_spaces(data, gym.spaces.Box(-1.0, 1.0, (4,), np.float32), act_space)


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "dqnlib", *args], capture_output=True, text=True, timeout=300
    )


def _refused(result, *words):
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def _refused_here(capsys, *args_and_words):
    """The same refusal from ``dqnlib.cli.main`` in this process (exit 2, one line)."""
    from dqnlib.cli import main

    *args, words = args_and_words
    code = main(list(args))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    for word in words:
        assert word in err[0], err[0]


def test_unusable_datasets_are_refused_with_one_line(tmp_path, capsys):
    obs_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    box = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    write_dataset("test/box-v0", episodes_of(obs_space, box, [3], ["term"]), "CartPole-v1",
                  obs_space, box, {}, "d")  # fmt: skip
    _refused(run_cli("offline", "test/box-v0"), "continuous", "Box")  # as a user sees it
    cartpole = gym.make("CartPole-v1")
    spaces = cartpole.observation_space, cartpole.action_space
    write_dataset("test/cut-v0", episodes_of(*spaces, [3], ["term"]), "CartPole-v1", *spaces,
                  {}, "d")  # fmt: skip
    with h5py.File(tmp_path / "datasets/test/cut-v0/data/main_data.hdf5", "a") as f:
        del f["episode_0/rewards"]
    _refused_here(capsys, "offline", "test/cut-v0", ("test/cut-v0", "rewards"))
    six = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    write_dataset("test/six-v0", episodes_of(six, gym.spaces.Discrete(2), [70], ["term"]), None,
                  six, gym.spaces.Discrete(2), {}, "d")  # fmt: skip
    _refused_here(capsys, "offline", "test/six-v0", ("names no environment", "--env"))
    run_dir = str(tmp_path / "r")
    _refused_here(capsys, "offline", "test/six-v0", "--env", "CartPole-v1", "--run-dir", run_dir,
                  ("observation space", "(6,)"))  # fmt: skip
    _refused_here(capsys, "offline", "test/none-v0", ("not found", "MINARI_DATASETS_PATH"))
    write_dataset("test/ok-v0", episodes_of(*spaces, [70], ["term"]), "CartPole-v1", *spaces,
                  {}, "d")  # fmt: skip
    _refused(run_cli("offline", "test/ok-v0", "--set", "train.learning_starts=100"),
             "train.learning_starts", "env-only key")  # fmt: skip
    for key in ("exploration.eps_start=0.5", "train.train_every=4", "distributed.actors=2"):
        _refused_here(capsys, "offline", "test/ok-v0", "--set", key,
                      (key.partition("=")[0], "env-only key"))  # fmt: skip
    _refused_here(capsys, "offline", "test/ok-v0", "--env", "Acrobot-v1", ("CartPole-v1",))
    assert not (tmp_path / "r").exists()  # a refused start leaves no run directory


def test_metadata_that_is_no_json_object_is_refused(tmp_path):
    data = tmp_path / "datasets/test/bad-v0/data"
    data.mkdir(parents=True)
    (data / "metadata.json").write_text(json.dumps([1, 2]))
    with pytest.raises(DatasetError, match="not a JSON object"):
        load_dataset("test/bad-v0")
    with pytest.raises(DatasetError, match="not found"):
        load_dataset(str(tmp_path / "nowhere"))
