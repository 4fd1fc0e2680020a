"""What the interruption tests share: ``dqnlib train`` started in a process group of its own
(as a terminal's foreground job), waited on until a file says it got somewhere, then sent a
signal to the whole group (as Ctrl-C in a terminal, or ``timeout``, sends it)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

#: A run that finishes an episode every 2 steps, so that its first 200 episodes (when
#: episodes.csv is first written) come at once, and keeps no periodic checkpoint before them.
TINY = [
    "--steps", "100000", "--set", "env_kwargs.max_episode_steps=2",
    "--set", "eval.every_steps=0", "--set", "early_stop.threshold=null",
    "--set", "checkpoint.every_steps=1000000", "--no-progress",
]  # fmt: skip


def start_train(args: list[str], cwd: Path) -> subprocess.Popen:
    """``python -m dqnlib train ARGS`` in a new process group, stdout and stderr apart.

    SIGINT is not ignored in it: a test process started in the background ignores SIGINT,
    and its children would inherit that."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"}
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "dqnlib", "train", *args], cwd=cwd, env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        )  # fmt: skip
    finally:
        signal.signal(signal.SIGINT, previous)


def wait_for(proc: subprocess.Popen, ready: Callable[[], bool], limit_s: float = 300) -> None:
    """Poll ``ready`` until it holds; fail if ``proc`` ends first or ``limit_s`` passes."""
    deadline = time.monotonic() + limit_s
    while not ready():
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the run ended first (exit code {proc.returncode})\n{out}{err}")
        assert time.monotonic() < deadline, "the run got nowhere in time"
        time.sleep(0.1)


def signal_group(proc: subprocess.Popen, signum: int, timeout: float = 120) -> tuple[str, str]:
    """Send ``signum`` to ``proc``'s process group; its stdout and stderr once it ended."""
    os.killpg(proc.pid, signum)
    return proc.communicate(timeout=timeout)
