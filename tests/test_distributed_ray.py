"""The Ray backend under a real local Ray: two actors learn CartPole, a killed actor is
restarted and the run goes on, a run resumes from its checkpoint, and no Ray process is left.
Skipped without the distributed extra (``pip install 'dqnlib[distributed]'``).

A Ray run costs 15 to 25 s of start and stop on 2 cores before it trains, and a minute or
more in all: these tests are in the slow tier (``pytest -m "soak or long"``); the default
suite tests the parts (tests/test_distributed_parts.py) and the sync backend's runs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hostile_helpers import ckpt_steps
from learning_seeds import seed
from ray_helpers import processes_mentioning
from signal_helpers import TINY, signal_group, start_train, wait_for

pytest.importorskip("ray")

from dqnlib.envs.make import make_env
from dqnlib.evaluation import evaluate, greedy_policy
from dqnlib.model_io import load_model

RAY = ["--set", "distributed.actors=2", "--set", 'distributed.backend="ray"', "--no-progress"]


def start(args: list[str], cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "MPLBACKEND": "Agg"}
    return subprocess.Popen(
        [sys.executable, "-m", "dqnlib", "train", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def finish(proc: subprocess.Popen, timeout: float = 400) -> tuple[int, str]:
    out, _ = proc.communicate(timeout=timeout)
    return proc.returncode, out


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def ray_events(run: Path) -> pd.DataFrame:
    return pd.read_csv(run / "events.csv")


def actors_with_episodes(run: Path) -> set[int]:
    """The actors with a row in episodes.csv so far (read while the run writes it)."""
    try:
        return set(pd.read_csv(run / "episodes.csv")["actor"])
    except (OSError, KeyError, pd.errors.EmptyDataError, pd.errors.ParserError):
        return set()


def assert_nothing_left(run: Path) -> None:
    events = ray_events(run)
    pids = events.loc[events["kind"].isin(["actor_started", "actor_lost"]), "pid"]
    temp_dirs = events.loc[events["kind"] == "ray_started", "temp_dir"]
    deadline = time.monotonic() + 15  # ray.shutdown has returned; the kernel reaps shortly
    while time.monotonic() < deadline and any(alive(int(p)) for p in pids):
        time.sleep(0.2)
    assert not [int(p) for p in pids if alive(int(p))], "an actor process outlived the run"
    for temp_dir in temp_dirs:
        assert not processes_mentioning(str(temp_dir)), processes_mentioning(str(temp_dir))


def fallback_temp_dir(run: Path) -> Path:
    """The run's ``dqnray-*`` directory (tmp_path is too long a path for Ray's sockets)."""
    temp_dir = Path(ray_events(run).query("kind == 'ray_started'")["temp_dir"].iloc[0])
    assert temp_dir.name.startswith("dqnray-"), temp_dir
    return temp_dir


def loop_started(run: Path) -> bool:
    """Whether events.csv has the ``ray_started`` row (written by the first round)."""
    try:
        return "ray_started" in set(ray_events(run)["kind"])
    except (OSError, KeyError, pd.errors.EmptyDataError, pd.errors.ParserError):
        return False


@pytest.mark.long
def test_ctrl_c_ends_a_ray_run_with_a_checkpoint_and_one_line_and_resume_continues(tmp_path):
    # Ctrl-C as a terminal sends it, to the process group (Ray's own processes ignore it),
    # once the first 200 episodes are on disk and long before a periodic checkpoint.
    run = tmp_path / "run"
    proc = start_train(["CartPole-v1", *TINY, "--run-dir", str(run), *RAY], tmp_path)
    wait_for(proc, (run / "episodes.csv").exists)
    out, err = signal_group(proc, signal.SIGINT)
    assert proc.returncode == 130, out + err
    (line,) = err.splitlines()
    assert line.startswith("interrupted (SIGINT) at env step ") and "checkpoint written" in line
    assert f"dqnlib train --resume {run} continues the run" in line
    (step,) = ckpt_steps(run)
    episodes = pd.read_csv(run / "episodes.csv")
    assert len(episodes) >= 200 and episodes["step"].max() <= step
    assert not fallback_temp_dir(run).exists()
    assert_nothing_left(run)
    rc, out = finish(start(["--resume", str(run), "--steps", str(step + 200), "--no-progress"],
                           tmp_path))  # fmt: skip
    assert rc == 0 and f"from its checkpoint at env step {step}" in out, out
    after = pd.read_csv(run / "episodes.csv")
    assert after["episode"].tolist() == list(range(len(after))) and len(after) > len(episodes)
    assert json.loads((run / "summary.json").read_text())["start_seconds"] > 0
    assert_nothing_left(run)


@pytest.mark.long
def test_sigterm_to_the_group_as_timeout_sends_it_ends_a_ray_run_as_cleanly(tmp_path):
    # `timeout` sends SIGTERM to its whole process group: Ray's raylet and GCS get it too.
    run = tmp_path / "run"
    proc = start_train(["CartPole-v1", *TINY, "--run-dir", str(run), *RAY], tmp_path)
    wait_for(proc, lambda: loop_started(run))
    out, err = signal_group(proc, signal.SIGTERM)
    assert proc.returncode == 143, out + err
    (line,) = err.splitlines()
    assert line.startswith("interrupted (SIGTERM) at env step ") and "checkpoint written" in line
    assert len(ckpt_steps(run)) == 1
    assert not fallback_temp_dir(run).exists()
    assert_nothing_left(run)


@pytest.mark.long
@pytest.mark.learning
def test_two_ray_actors_learn_cartpole_to_a_greedy_475_and_leave_no_process(tmp_path):
    run = tmp_path / "run"
    proc = start(
        [
            "CartPole-v1",
            "--preset",
            "ddqn",
            "--seed",
            str(seed(0)),
            "--steps",
            "20000",
            "--set",
            "eval.every_steps=2000",
            "--set",
            "eval.episodes=10",
            "--set",
            "distributed.send_block=25",
            "--run-dir",
            str(run),
            *RAY,
        ],
        tmp_path,
    )
    rc, out = finish(proc)
    assert rc == 0, out
    evals = pd.read_csv(run / "eval.csv")  # greedy, 10 episodes, every 2,000 env steps
    assert evals["mean_return"].max() >= 475, evals  # learned within the 20,000-step budget
    # The preset freezes learning once an evaluation reaches 475: model.pt is that policy.
    # A Ray run is not reproducible, so on other start states it is held to a looser bar.
    network, _ = load_model(run / "model.pt")
    returns = evaluate(greedy_policy(network), make_env("CartPole-v1"), 10, seed=123)
    assert np.mean(returns) >= 300, returns
    episodes = pd.read_csv(run / "episodes.csv")
    assert set(episodes["actor"]) == {0, 1}
    assert episodes["episode"].tolist() == list(range(len(episodes)))
    throughput = pd.read_csv(run / "throughput.csv")
    assert {"learner", "actor0", "actor1", "shard0"} <= set(throughput["source"])
    learner = throughput[throughput["source"] == "learner"]
    # rates over the run (the last interval may have no update: the preset freezes learning)
    assert learner["env_steps_per_s"].max() > 0 and learner["updates_per_s"].max() > 0
    assert_nothing_left(run)


@pytest.mark.long
@pytest.mark.learning
def test_two_ray_actors_learn_the_recall_task_with_r2d2(tmp_path):
    """Issue 35: the actors carry their LSTM states and ship one-step transitions with them;
    each shard cuts every (actor, env) stream into sequences that start at the state stored
    with them. A memoryless policy scores 0 on the recall task (chance); the run's policy
    recalls the bit."""
    run = tmp_path / "run"
    settings = [
        "network.hidden_sizes=[32]", "network.recurrent_size=16", "train.learning_starts=200",
        "train.batch_size=16", "exploration.eps_steps=400", "eval.every_steps=500",
        "eval.episodes=20", "checkpoint.every_steps=0", "distributed.envs_per_actor=2",
        "distributed.send_block=20", "distributed.replay_ratio=0.5",
    ]  # fmt: skip
    args = ["dqnlib/Recall-v0", "--preset", "r2d2", "--seed", str(seed(0)), "--steps", "1500"]
    proc = start([*args, *(x for s in settings for x in ("--set", s)), "--run-dir", str(run),
                  *RAY], tmp_path)  # fmt: skip
    rc, out = finish(proc)
    assert rc == 0, out
    network, _ = load_model(run / "model.pt")
    returns = evaluate(greedy_policy(network), make_env("dqnlib/Recall-v0"), 100, seed=123)
    assert np.mean(returns) >= 0.8, returns  # rewards +1 / -1: 0.8 is 90% recalled
    episodes = pd.read_csv(run / "episodes.csv")
    assert set(episodes["actor"]) == {0, 1}
    assert_nothing_left(run)


@pytest.mark.long
def test_an_actor_killed_by_its_pid_is_restarted_and_the_run_then_resumes(tmp_path):
    """One run, with prioritized partitions (the thesis' failure partition) in its shard:
    its actor 0 is killed by its process id mid-run (the run finishes, the loss is an event,
    no episode index is lost or doubled), then the run resumes from its checkpoint to a
    larger total with the replay it had."""
    run = tmp_path / "run"
    proc = start(
        [
            "CartPole-v1",
            "--preset",
            "ddqn-failure",  # the partitioned memory: failures routed on the actors
            "--set",
            "replay.sampler=prioritized",  # worker-side priorities, sent back to the shard
            "--seed",
            "1",
            "--steps",
            "4000",
            "--set",
            "eval.every_steps=0",
            "--set",
            "early_stop.threshold=null",
            "--set",
            "checkpoint.every_steps=1000",
            "--run-dir",
            str(run),
            *RAY,
        ],
        tmp_path,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (run / "events.csv").exists():
            started = ray_events(run)
            started = started[started["kind"] == "actor_started"]
            if len(started) == 2:
                break
        time.sleep(0.2)
    assert proc.poll() is None, finish(proc)[1]
    # Kill it mid-run: once an episode of actor 0 is on disk (the first checkpoint, at 1,000
    # of the 4,000 steps, flushes the log at the latest), not after a sleep.
    while time.monotonic() < deadline and proc.poll() is None:
        if 0 in actors_with_episodes(run):
            break
        time.sleep(0.2)
    assert proc.poll() is None, finish(proc)[1]
    victim = int(started.loc[started["actor"] == 0, "pid"].iloc[0])
    os.kill(victim, signal.SIGKILL)
    rc, out = finish(proc)
    assert rc == 0, out
    assert "done: " in out
    events = ray_events(run)
    lost = events[events["kind"] == "actor_lost"]
    assert len(lost) == 1 and int(lost["actor"].iloc[0]) == 0, events
    assert int(lost["pid"].iloc[0]) != victim and "running episode is lost" in lost["note"].iloc[0]
    episodes = pd.read_csv(run / "episodes.csv")
    assert episodes["episode"].tolist() == list(range(len(episodes)))  # none lost or twice
    after = episodes[episodes["step"] > int(lost["step"].iloc[0])]
    assert (after["actor"] == 0).any(), "the restarted actor sent no episode"
    assert_nothing_left(run)

    before, updates_before = episodes, pd.read_csv(run / "updates.csv")["update"].iloc[-1]
    rc, out = finish(start(["--resume", str(run), "--steps", "6000", "--no-progress"], tmp_path))
    assert rc == 0, out
    assert "resuming" in out and "done: " in out
    episodes = pd.read_csv(run / "episodes.csv")
    assert episodes["episode"].tolist() == list(range(len(episodes)))
    assert len(episodes) > len(before) and episodes["step"].iloc[-1] > before["step"].iloc[-1]
    steps = int(out.split("done: ")[1].split(" steps")[0])
    assert 6000 <= steps < 6000 + 2 * 2 * 50  # at most two blocks per actor past the total
    updates = pd.read_csv(run / "updates.csv")["update"]
    assert updates.is_monotonic_increasing and updates.iloc[-1] > updates_before
    shard = pd.read_csv(run / "throughput.csv")
    shard = shard[shard["source"] == "shard0"]["transitions"]
    assert shard.iloc[-1] > 4000  # the first part's transitions came back with the shard
    assert_nothing_left(run)


@pytest.mark.long
def test_a_ray_run_on_an_imported_env_with_a_dict_frame_stack_observation(tmp_path):
    # The env is registered by a module given with --import: every actor and shard process
    # of Ray is fresh and must import it too. Its Dict observation holds a uint8 frame stack
    # (stored once per frame on the shard) and blocks travel lz4-compressed.
    module = Path(__file__).with_name("space_envs.py")  # relative to the driver's cwd too
    (tmp_path / "space_envs.py").write_text(module.read_text())
    run = tmp_path / "run"
    proc = start(
        ["dqnlib-test/StackedDict-v0", "--import", "space_envs.py", "--preset", "ddqn",
         "--steps", "800", "--set", "train.learning_starts=200", "--set", "eval.every_steps=400",
         "--set", "eval.episodes=2", "--set", 'distributed.compress="lz4"',
         "--run-dir", str(run), *RAY],
        tmp_path,
    )  # fmt: skip
    rc, out = finish(proc)
    assert rc == 0, out
    assert "warning" not in out, out  # read-only batches from the object store are copied
    episodes = pd.read_csv(run / "episodes.csv")
    assert set(episodes["actor"]) == {0, 1} and episodes["step"].iloc[-1] >= 800
    assert len(pd.read_csv(run / "eval.csv")) >= 2 and (run / "model.pt").is_file()
    assert_nothing_left(run)


@pytest.mark.long
def test_an_actor_that_cannot_start_is_one_line_and_exit_code_2(tmp_path):
    # The module registers its env in the driver only (not in Ray's worker processes), so the
    # actors cannot make it: the run must end with one line naming the cause, not a traceback.
    (tmp_path / "driver_only.py").write_text(
        "import sys\nimport gymnasium as gym\n"
        "if 'default_worker' not in sys.argv[0]:\n"
        "    gym.register('driver-only/CartPole-v1', entry_point="
        "'gymnasium.envs.classic_control:CartPoleEnv', max_episode_steps=500)\n"
    )
    proc = start(["driver-only/CartPole-v1", "--import", "driver_only.py", "--steps", "500",
                  "--run-dir", str(tmp_path / "run"), *RAY], tmp_path)  # fmt: skip
    rc, out = finish(proc, timeout=200)
    assert rc == 2, out
    assert "Traceback" not in out, out
    (line,) = [line for line in out.splitlines() if "error:" in line]
    assert "could not start" in line and "driver-only" in line, line
