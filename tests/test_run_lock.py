"""The run-directory lock: other processes and other locks refused, stale locks taken over."""

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap

import pytest

from dqnlib.run.lock import RunLock, RunLockedError, RunLockError, break_lock

HOLD = textwrap.dedent(
    """
    import os, sys, time
    from dqnlib.run.lock import RunLock
    lock = RunLock(sys.argv[1], command="holder")
    lock.acquire()
    if sys.argv[2] == "fork":
        child = os.fork()
        if child == 0:
            time.sleep(60)
            os._exit(0)
        print(child, flush=True)
    print("locked", flush=True)
    sys.stdin.read()
    lock.release()
    """
)


def _holder(run_dir, mode="plain"):
    """A child process holding the lock; returns it once the lock is taken."""
    child = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(run_dir), mode],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    lines = [child.stdout.readline().strip()]
    if mode == "fork":
        lines.append(child.stdout.readline().strip())
    assert lines[-1] == "locked", lines
    return child, lines


def test_a_second_process_is_refused_naming_the_holder_until_it_exits(tmp_path):
    child, _ = _holder(tmp_path)
    try:
        with pytest.raises(RunLockedError) as refused:
            RunLock(tmp_path).acquire()
        message = str(refused.value)
        assert "\n" not in message
        assert f"pid {child.pid} on host {socket.gethostname()}" in message
        assert f"dqnlib unlock {tmp_path}" in message and ".lock" in message
        assert isinstance(refused.value, ValueError)
    finally:
        child.communicate("")
    assert child.returncode == 0
    assert not (tmp_path / ".lock").exists()
    with RunLock(tmp_path, command="second") as lock:
        assert lock.held
        holder = json.loads((tmp_path / ".lock").read_text())
        assert holder["pid"] == os.getpid() and holder["command"] == "second"
        assert holder["host"] == socket.gethostname() and holder["started"]
    assert not lock.held and not (tmp_path / ".lock").exists()


def test_a_killed_holders_lock_is_taken_over(tmp_path):
    child, _ = _holder(tmp_path)
    child.send_signal(signal.SIGKILL)
    child.communicate()
    assert json.loads((tmp_path / ".lock").read_text())["pid"] == child.pid  # left behind
    with RunLock(tmp_path):
        assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()


def test_a_forked_child_does_not_keep_the_lock(tmp_path):
    child, lines = _holder(tmp_path, "fork")
    grandchild = int(lines[0])
    try:
        child.send_signal(signal.SIGKILL)
        child.wait()
        os.kill(grandchild, 0)  # still running, with the lock file descriptor closed
        with RunLock(tmp_path):
            pass
    finally:
        os.kill(grandchild, signal.SIGKILL)
        child.stdout.close()


def test_a_second_lock_in_the_same_process_is_refused(tmp_path):
    first = RunLock(tmp_path / "run")
    first.acquire()
    try:
        with pytest.raises(RunLockedError, match=f"pid {os.getpid()} on host"):
            RunLock(tmp_path / "run").acquire()
        with pytest.raises(RunLockedError, match=f"pid {os.getpid()} on host"):
            first.acquire()
    finally:
        first.release()
    with RunLock(tmp_path / "run"):
        pass


def test_a_stale_lock_file_of_a_dead_process_is_taken_over(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    stale = {"pid": int(dead.stdout), "host": socket.gethostname(), "command": "old"}
    (tmp_path / ".lock").write_text(json.dumps(stale))
    with RunLock(tmp_path):
        assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()


def test_break_lock_removes_a_stale_lock_and_refuses_a_held_one(tmp_path):
    assert break_lock(tmp_path) is None
    stale = {"pid": 1234567, "host": "elsewhere", "command": "old"}
    (tmp_path / ".lock").write_text(json.dumps(stale))
    assert break_lock(tmp_path) == stale
    assert not (tmp_path / ".lock").exists()
    child, _ = _holder(tmp_path)
    try:
        with pytest.raises(RunLockedError, match=f"pid {child.pid} .* which is running"):
            break_lock(tmp_path)
        assert (tmp_path / ".lock").exists()
        with pytest.raises(RunLockedError, match="--force does not break a lock whose holder"):
            break_lock(tmp_path, force=True)  # alive on this host: never forced out
        assert (tmp_path / ".lock").exists()
        held_elsewhere = {"pid": child.pid, "host": "elsewhere", "command": "train"}
        (tmp_path / ".lock").write_text(json.dumps(held_elsewhere))  # the flock stays held
        with pytest.raises(RunLockedError, match="which may still run on that machine"):
            break_lock(tmp_path)
        assert break_lock(tmp_path, force=True) == held_elsewhere
        assert not (tmp_path / ".lock").exists()
    finally:
        child.communicate("")


def test_a_symlinked_lock_file_or_a_file_as_run_dir_is_refused(tmp_path):
    target = tmp_path / "elsewhere"
    target.write_text("keep")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / ".lock").symlink_to(target)
    with pytest.raises(RunLockError, match=r"\.lock is a symlink"):
        RunLock(tmp_path / "run").acquire()
    assert target.read_text() == "keep"
    with pytest.raises(RunLockError, match="is not a directory"):
        RunLock(target).acquire()
