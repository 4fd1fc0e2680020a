"""The reaper of a local Ray: what it finds under a session directory, and what it stops."""

import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dqnlib.distributed.reaper import Reaper, ray_processes_using, reap

HOLDER = "import sys, time; f = open(sys.argv[1]); time.sleep(60)"
SPEC = importlib.util.find_spec("ray")
if SPEC is None:
    pytest.skip("Ray is not installed", allow_module_level=True)
RAY_HOME = str(Path(SPEC.origin).parent)  # a Ray program's command line names it


def _holder(path, *words):
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(path), *words])
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and proc.pid not in ray_processes_using(path.parent):
        if proc.poll() is not None or not words:
            break
        time.sleep(0.05)
    return proc


def test_a_ray_process_holding_a_file_of_the_session_is_found_and_stopped(tmp_path):
    (tmp_path / "log").write_text("")
    ray_like = _holder(tmp_path / "log", RAY_HOME)
    other = _holder(tmp_path / "log")  # holds the file, but is no Ray process
    try:
        found = ray_processes_using(tmp_path)
        assert ray_like.pid in found and other.pid not in found
        assert ray_processes_using(tmp_path, spare=ray_like.pid) == []
        assert reap(tmp_path, grace=5) == [ray_like.pid]
        assert ray_like.wait(timeout=5) == -15  # SIGTERM was enough
        assert other.poll() is None
    finally:
        for proc in (ray_like, other):
            proc.kill()
            proc.wait()


def test_the_watcher_reaps_when_its_pipe_closes(tmp_path):
    (tmp_path / "log").write_text("")
    ray_like = _holder(tmp_path / "log", RAY_HOME)
    try:
        reaper = Reaper(tmp_path)
        time.sleep(0.5)
        assert ray_like.poll() is None  # nothing happens while the run lives
        reaper.close()
        assert reaper.process.returncode == 0 and ray_like.wait(timeout=5) == -15
    finally:
        ray_like.kill()
        ray_like.wait()
