"""Checkpoint files: safe serialisation, atomic writes, keep-K, corruption, failed writes."""

import json
import os
import pickle

import numpy as np
import pytest
import torch

from dqnlib.checkpoint import CheckpointError, CheckpointManager
from dqnlib.serialization import dumps, from_safe, loads, to_safe


def test_state_round_trips_through_the_safe_format():
    rng = np.random.default_rng(7)
    rng.random(3)
    state = {
        "floats": np.arange(6, dtype=np.float32).reshape(2, 3),
        "bytes": np.array([1, 2, 255], dtype=np.uint8),
        "flags": np.array([True, False]),
        "keys": np.array(["far", "above"]),
        "objects": np.array(["x", "y"], dtype=object),
        "rng": rng.bit_generator.state,
        "tensor": torch.ones(2),
        "nested": [1, 2.5, None, "s", np.int64(4)],
    }
    back = loads(dumps(state))
    for name in ("floats", "bytes", "flags", "keys", "objects"):
        assert back[name].dtype == state[name].dtype
        np.testing.assert_array_equal(back[name], state[name])
    assert back["rng"] == state["rng"]
    restored = np.random.default_rng()
    restored.bit_generator.state = back["rng"]
    assert restored.random() == rng.random()
    assert torch.equal(back["tensor"], state["tensor"])
    assert back["nested"] == [1, 2.5, None, "s", 4]
    assert from_safe(to_safe({"a": 1})) == {"a": 1}


class Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _plant(manager, step, data):
    path = manager.directory / f"ckpt-{step:012d}.pt"
    manager.directory.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    import hashlib

    manifest = {
        "format": 1,
        "step": step,
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    path.with_suffix(".json").write_text(json.dumps(manifest))


def test_a_payload_that_would_run_code_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"
    manager = CheckpointManager(tmp_path / "ckpt")
    # A valid checksum: only the unpickler stands between the file and the code.
    _plant(manager, 10, pickle.dumps({"agent": Exploit(marker)}))
    with pytest.raises(CheckpointError, match="refused to load"):
        manager.load(10)
    assert not marker.exists()
    torch.save({"agent": Exploit(marker)}, tmp_path / "torch_saved.pt")
    with pytest.raises(ValueError, match="refused to load"):
        loads((tmp_path / "torch_saved.pt").read_bytes())
    assert not marker.exists()


def test_keeps_the_last_k_and_loads_the_newest(tmp_path):
    manager = CheckpointManager(tmp_path, keep=2)
    for step in (100, 200, 300):
        manager.save({"step": step, "x": np.full(3, step)}, step)
    assert manager.steps() == [200, 300]
    state, step = manager.load_latest()
    assert step == 300 and state["step"] == 300
    assert not list(tmp_path.glob("*.tmp*"))


def test_corrupt_newest_checkpoint_is_reported_and_the_previous_used(tmp_path):
    manager = CheckpointManager(tmp_path, keep=3)
    manager.save({"step": 1}, 1)
    path = manager.save({"step": 2}, 2)
    path.write_bytes(path.read_bytes()[:-10])  # truncated
    with pytest.warns(UserWarning, match=r"ckpt-000000000002.pt is corrupt or truncated"):
        state, step = manager.load_latest()
    assert step == 1 and state["step"] == 1


def test_a_checkpoint_without_manifest_is_incomplete_and_ignored(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save({"step": 1}, 1)
    (tmp_path / "ckpt-000000000002.pt").write_bytes(b"half written")
    assert manager.load_latest()[1] == 1


def test_failed_write_leaves_previous_checkpoint_intact_and_is_reported(tmp_path, monkeypatch):
    manager = CheckpointManager(tmp_path)
    manager.save({"step": 1, "w": np.ones(4)}, 1)
    before = sorted(p.name for p in tmp_path.iterdir())

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(CheckpointError, match=r"No space left on device.*previous checkpoints"):
        manager.save({"step": 2, "w": np.ones(4)}, 2)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    state, step = manager.load_latest()
    assert step == 1 and np.array_equal(state["w"], np.ones(4))


def test_no_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(CheckpointError, match=r"no checkpoint in"):
        CheckpointManager(tmp_path / "missing").load_latest()
