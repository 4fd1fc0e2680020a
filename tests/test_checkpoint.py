"""Checkpoint files: safe serialisation, atomic writes, keep-K, corruption, failed writes."""

import json
import os
import pickle
import signal
import subprocess
import sys

import numpy as np
import pytest
import torch

from dqnlib.run.checkpoint import CheckpointError, CheckpointManager, atomic_write
from dqnlib.run.serialization import dumps, from_safe, loads, to_safe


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


def _trainer_like(step):
    return {"state": {"step": step}, "w": np.full(2, step)}


def _rename(directory, old, new):
    for suffix in (".pt", ".json"):
        (directory / f"ckpt-{old:012d}{suffix}").rename(directory / f"ckpt-{new:012d}{suffix}")


def test_a_checkpoint_renamed_to_a_higher_step_is_skipped_with_a_warning(tmp_path):
    manager = CheckpointManager(tmp_path, keep=5)
    for step in (100, 500):
        manager.save(_trainer_like(step), step)
    _rename(tmp_path, 500, 900)
    with pytest.warns(UserWarning, match=r"ckpt-000000000900.pt is step 500 by its manifest"):
        state, step = manager.load_latest()
    assert step == 100 and state["state"]["step"] == 100
    manifest = tmp_path / "ckpt-000000000900.json"
    manifest.write_text(json.dumps({**json.loads(manifest.read_text()), "step": 900}))
    with pytest.raises(CheckpointError, match=r"900.pt holds the state of step 500, not 900"):
        manager.load(900)
    (tmp_path / "ckpt-9999.json").write_text(manifest.read_text())  # not a name save gives
    assert manager.steps() == [100, 900]


def test_pruning_never_deletes_a_live_processs_temporary_files(tmp_path):
    manager = CheckpointManager(tmp_path, keep=1)
    writer = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                              stdin=subprocess.PIPE)  # fmt: skip
    exited = subprocess.Popen([sys.executable, "-c", "pass"])
    exited.wait()  # its pid is free now
    live = tmp_path / f".ckpt-000000000002.pt.tmp-{writer.pid}"
    orphans = [
        tmp_path / f".ckpt-000000000002.pt.tmp-{os.getpid()}",
        tmp_path / f".ckpt-000000000002.json.tmp-{exited.pid}",
    ]
    try:
        for path in (live, *orphans):
            path.write_bytes(b"partial")
        manager.save({"x": 1}, 1)
        assert live.exists()
        assert not any(path.exists() for path in orphans)
    finally:
        writer.communicate(b"")


def test_atomic_write_removes_the_temporary_a_killed_writer_left_for_the_same_file(tmp_path):
    exited = subprocess.Popen([sys.executable, "-c", "pass"])
    exited.wait()
    orphan = tmp_path / f".model.pt.tmp-{exited.pid}"
    other = tmp_path / f".config.json.tmp-{exited.pid}"  # another file's: not this write's job
    orphan.write_bytes(b"half")
    other.write_bytes(b"half")
    atomic_write(tmp_path / "model.pt", b"whole")
    assert (tmp_path / "model.pt").read_bytes() == b"whole"
    assert not orphan.exists() and other.exists()


def test_a_protected_step_survives_pruning(tmp_path):
    manager = CheckpointManager(tmp_path, keep=1)
    manager.save(_trainer_like(1), 1)
    manager.keep_step(1)
    for step in (2, 3):
        manager.save(_trainer_like(step), step)
    assert manager.steps() == [1, 3]
    assert manager.load(1)["state"]["step"] == 1
    with pytest.raises(ValueError, match="no checkpoint at step 7"):
        manager.keep_step(7)


PRUNE = """
import sys
from dqnlib.run.checkpoint import CheckpointManager
manager = CheckpointManager(sys.argv[1], keep=1)
manager.save({"state": {"step": 1}}, 1)
manager.save({"state": {"step": 2}}, 2)
"""


def test_a_kill_inside_pruning_leaves_the_newest_checkpoint_and_is_cleaned_later(tmp_path):
    env = {**os.environ, "DQNLIB_FAULT": "checkpoint.prune"}
    child = subprocess.run([sys.executable, "-c", PRUNE, str(tmp_path)], env=env)
    assert child.returncode == -signal.SIGKILL
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["ckpt-000000000001.pt", "ckpt-000000000002.json", "ckpt-000000000002.pt"]
    manager = CheckpointManager(tmp_path, keep=1)
    assert manager.load_latest()[1] == 2
    manager.save({"state": {"step": 3}}, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "ckpt-000000000003.json",
        "ckpt-000000000003.pt",
    ]


@pytest.mark.parametrize(
    ("manifest", "reason"),
    [
        (b"", r"manifest .*ckpt-000000000002.json is empty \(0 bytes\)"),
        (b"\x00garbage", r"manifest .* is not JSON: \w"),
        (b"[1, 2]", r"manifest .* is not a JSON object"),
        (b'{"step": 2, "bytes": "7", "sha256": "0"}', r"manifest .* has no valid 'bytes': '7'"),
    ],
)
def test_a_bad_manifest_gives_a_reason_and_the_previous_checkpoint_is_used(
    tmp_path, manifest, reason
):
    manager = CheckpointManager(tmp_path)
    manager.save({"state": {"step": 1}}, 1)
    manager.save({"state": {"step": 2}}, 2)
    (tmp_path / "ckpt-000000000002.json").write_bytes(manifest)
    with pytest.raises(CheckpointError, match=reason):
        manager.load(2)
    with pytest.warns(UserWarning, match=reason):
        assert manager.load_latest()[1] == 1


def test_a_zero_byte_payload_gives_a_reason(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save({"x": 1}, 1)
    (tmp_path / "ckpt-000000000001.pt").write_bytes(b"")
    with pytest.raises(CheckpointError, match=r"ckpt-000000000001.pt is empty \(0 bytes\)"):
        manager.load(1)
    _plant(manager, 2, b"")  # a manifest that agrees with the empty file
    with pytest.raises(CheckpointError, match=r"ckpt-000000000002.pt is empty \(0 bytes\)"):
        manager.load(2)


def test_state_arrays_that_share_one_buffer_save_and_load_without_a_warning():
    # Ray unpickles a replay shard's state with its arrays as read-only views of one buffer;
    # two of them starting at one address with different dtypes (or two empty arrays) made
    # torch.save refuse the checkpoint, now and then, mid-run.
    import warnings

    buffer = np.arange(32, dtype=np.uint8)
    state = {
        "as_floats": buffer[:16].view(np.float32),
        "as_bytes": buffer[:16],
        "rest": buffer[16:],
        "empty_f": np.zeros(0, np.float32),
        "empty_i": np.zeros(0, np.int64),
    }
    for array in state.values():
        array.flags.writeable = False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = loads(dumps(state))
    for key, array in state.items():
        assert back[key].dtype == array.dtype
        np.testing.assert_array_equal(back[key], array)


def test_a_newer_bad_manifest_behind_a_preferred_boundary_checkpoint_is_named(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save({"x": 1}, 10, boundary=True)
    manager.save({"x": 2}, 20, boundary=False)  # mid-episode: intact, passed over quietly
    manager.save({"x": 3}, 30, boundary=False)
    (tmp_path / "ckpt-000000000030.json").write_bytes(b"")
    with pytest.warns(UserWarning, match=r"skipped 1 checkpoint\(s\): .*ckpt-000000000030"):
        assert manager.load_latest(prefer_boundary=True)[1] == 10


def test_a_resume_here_checkpoint_is_preferred_like_a_boundary_one(tmp_path):
    manager = CheckpointManager(tmp_path)
    manager.save({"x": 1}, 10, boundary=True)
    manager.save({"x": 2}, 20, boundary=False, resume_here=True)
    manager.save({"x": 3}, 30, boundary=False)
    assert manager.load_latest(prefer_boundary=True) == ({"x": 2}, 20)


def test_retire_after_removes_only_the_newer_checkpoints(tmp_path):
    manager = CheckpointManager(tmp_path, keep=5)
    for step in (10, 20, 30):
        manager.save({"x": step}, step)
    assert manager.retire_after(10) == [20, 30]
    assert manager.steps() == [10] and sorted(p.name for p in tmp_path.iterdir()) == [
        "ckpt-000000000010.json",
        "ckpt-000000000010.pt",
    ]
