"""Ray runs that fail apart (issue 39, cause 6): an actor whose env raises is restarted like
one that died (the event names the error) or given up, the others going on; when every actor
is given up the run ends saved, with one line and exit code 2; a SIGKILLed learner leaves no
Ray process behind. A Ray run costs 15-25 s of start and stop here: the slow tier."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pandas as pd
import pytest
from ray_helpers import processes_mentioning
from test_distributed_ray import (
    RAY,
    assert_nothing_left,
    finish,
    loop_started,
    ray_events,
    start,
)

pytest.importorskip("ray")

RAISING = """
import os, sys
import gymnasium as gym

MARKER = {marker!r}


class Raising(gym.Wrapper):
    \"\"\"CartPole whose step raises at its 300th step in a Ray worker ({when}).\"\"\"

    def __init__(self, env):
        super().__init__(env)
        self.t = 0

    def step(self, action):
        self.t += 1
        in_worker = "default_worker" in sys.argv[0]
        if in_worker and self.t >= 300 and ({always} or not os.path.exists(MARKER)):
            open(MARKER, "w").close()
            raise ValueError("boom in the env")
        return self.env.step(action)


gym.register("raising/CartPole-v1", lambda **kw: Raising(gym.make("CartPole-v1")))
"""


def _module(tmp_path: Path, always: bool) -> None:
    text = RAISING.format(marker=str(tmp_path / "raised"), always=always,
                          when="every time from then on" if always else "once in all")  # fmt: skip
    (tmp_path / "raising_env.py").write_text(text)


def _train(tmp_path: Path, steps: int, *extra: str):
    run = tmp_path / "run"
    args = ["raising/CartPole-v1", "--import", "raising_env.py", "--steps", str(steps),
            "--set", "eval.every_steps=0", "--set", "early_stop.threshold=null",
            "--set", "checkpoint.every_steps=1000", "--run-dir", str(run), *extra,
            *RAY]  # fmt: skip
    return run, start(args, tmp_path)


@pytest.mark.long
def test_an_actor_whose_env_raises_is_restarted_and_the_run_goes_on(tmp_path):
    _module(tmp_path, always=False)
    run, proc = _train(tmp_path, 3000)
    rc, out = finish(proc)
    assert rc == 0 and "Traceback" not in out, out
    events = ray_events(run)
    lost = events[events["kind"] == "actor_lost"]
    assert len(lost) == 1, events
    note = lost["note"].iloc[0]
    assert "its env raised ValueError: boom in the env" in note and "restarted" in note, note
    episodes = pd.read_csv(run / "episodes.csv")  # the last one may still run at the end
    assert set(episodes["actor"]) == {0, 1}
    assert int(out.split("done: ")[1].split(" steps")[0]) >= 3000, out
    assert episodes["episode"].tolist() == list(range(len(episodes)))
    assert_nothing_left(run)


@pytest.mark.long
def test_when_every_actors_env_raises_the_run_ends_saved_with_one_line(tmp_path):
    _module(tmp_path, always=True)
    run, proc = _train(tmp_path, 20000, "--set", "distributed.max_restarts=1")
    rc, out = finish(proc)
    assert rc == 2 and "Traceback" not in out, out
    (line,) = [line for line in out.splitlines() if line.startswith("dqnlib train: error:")]
    assert "every actor of the distributed run died" in line and "boom in the env" in line
    events = ray_events(run)
    assert (events["kind"] == "actor_dead").sum() == 2, events
    assert (run / "model.pt").is_file() and list((run / "checkpoints").glob("*.json"))
    summary = (run / "summary.json").read_text()
    assert "every actor of the distributed run died" in summary
    assert_nothing_left(run)


@pytest.mark.long
def test_a_sigkilled_learner_leaves_no_ray_process_after_10_s(tmp_path):
    run = tmp_path / "run"
    proc = start(["CartPole-v1", "--steps", "200000", "--run-dir", str(run), *RAY], tmp_path)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None and not loop_started(run):
        time.sleep(0.2)
    assert proc.poll() is None, finish(proc)[1]
    temp_dir = str(ray_events(run).query("kind == 'ray_started'")["temp_dir"].iloc[0])
    assert processes_mentioning(temp_dir), "no Ray process found to begin with"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and processes_mentioning(temp_dir):
        time.sleep(0.2)
    assert not processes_mentioning(temp_dir), processes_mentioning(temp_dir)
