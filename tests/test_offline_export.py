"""A run's replay out as a Minari dataset: rows in stored order, episodes chained by hand-made
known values, and a real run's replay round-tripping (export -> load) with every transition,
the partitions' rows included; n-step replays refused with one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("minari")

from dqnlib import build_trainer
from dqnlib.config import config_from_dict
from dqnlib.offline.dataset import DatasetError, fill_replay, load_dataset
from dqnlib.offline.export import chain_episodes, export_replay, storage_order
from dqnlib.replay import ReplayBuffer
from dqnlib.run.checkpoint import CheckpointManager


@pytest.fixture(autouse=True)
def _datasets_here(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))


def test_a_full_storage_starts_at_its_cursor():
    assert storage_order({"size": 5, "cursor": 2}).tolist() == [2, 3, 4, 0, 1]
    assert storage_order({"size": 3, "cursor": 3}).tolist() == [0, 1, 2]
    assert storage_order({"size": 4, "cursor": 0}).tolist() == [0, 1, 2, 3]


def test_episodes_end_at_a_terminal_or_where_the_chain_breaks():
    # rows 0-1 chain (0->1->2), row 1 terminal; row 2 starts anew (5->6); row 3 does not
    # start at 6 (a truncation or another env): cut; rows 3-4 chain, the replay ends.
    obs = np.array([[0.0], [1.0], [5.0], [7.0], [8.0]])
    next_obs = np.array([[1.0], [2.0], [6.0], [8.0], [9.0]])
    discount = np.array([0.99, 0.0, 0.99, 0.99, 0.99])
    rows = {"obs": obs, "next_obs": next_obs, "discount": discount}
    assert list(chain_episodes(rows)) == [(0, 1, True), (2, 2, False), (3, 4, False)]


def _run(tmp_path, **returns):
    config = config_from_dict(
        {
            "env_id": "CartPole-v1",
            "network": {"hidden_sizes": [16]},
            "returns": {"n_step": 1, **returns},
            "train": {"total_steps": 400, "learning_starts": 10_000},
            "eval": {"every_steps": 0},
            "early_stop": {"source": "train"},
            "checkpoint": {"every_steps": 400},
            "replay": {
                "capacity": 300,
                "partitions": [
                    {"name": "failure", "capacity": 50, "share": 8, "route": "terminated"}
                ],
            },
        }
    )
    run_dir = tmp_path / "run"
    build_trainer(config, run_dir, progress=False).run()
    return run_dir


def _rows(storage):
    fields = ("obs", "action", "reward", "discount", "next_obs")
    arrays = [
        np.asarray(storage[k], dtype=np.float64).reshape(int(storage["size"]), -1) for k in fields
    ]
    return sorted(map(tuple, np.concatenate(arrays, axis=1).tolist()))


@pytest.mark.long
def test_a_runs_replay_round_trips_with_every_transition(tmp_path):
    run_dir = _run(tmp_path)
    state, step = CheckpointManager(run_dir / "checkpoints").load_latest()
    saved = state["replay"]
    wrapped = saved["main"]["storage"]
    assert wrapped["size"] == 300 and wrapped["cursor"] != 0  # overwritten: order matters
    recording = export_replay(run_dir, "test/replay-v0")
    data = load_dataset("test/replay-v0")
    assert data.provenance["source"] == "replay"
    assert data.provenance["checkpoint_step"] == step
    failures = int(saved["partitions"][0]["storage"]["size"])
    assert data.provenance["parts"] == {"main": 300, "failure": failures}
    assert recording.steps == data.transitions == 300 + failures
    # every terminal transition went to the failure part: each is a one-step episode
    ended = [e for e in data.episodes if e.terminations[-1]]
    assert len(ended) == failures and all(len(e) == 1 for e in ended)
    # loaded back as one-step transitions, the dataset's rows are the replay's, exactly
    replay = ReplayBuffer(data.transitions, (4,), np.float32)
    fill_replay(data, replay, n_step=1, gamma=0.99)
    back = _rows(replay.state_dict()["storage"])
    assert back == sorted(_rows(wrapped) + _rows(saved["partitions"][0]["storage"]))


def test_an_n_step_replay_is_refused_with_one_line(tmp_path, capsys):
    from dqnlib.cli import main

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    config = {"env_id": "CartPole-v1", "returns": {"n_step": 3}}
    (run_dir / "config.json").write_text(json.dumps(config))
    with pytest.raises(DatasetError, match="3-step returns"):
        export_replay(run_dir, "test/replay-v0")
    code = main(["dataset", str(run_dir), "--from-replay", "--out", "test/replay-v1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "3-step" in err[0], err
