"""--import: a user's env and parts by registered name from the CLI, then eval and --resume;
and nothing read from a run directory may import a module."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

USER_MODULE = '''
import gymnasium as gym
import numpy as np

import dqnlib


class Chain(gym.Env):
    """Walk right along 5 cells to the goal (+1, terminal); observations are one-hot."""

    observation_space = gym.spaces.Box(0.0, 1.0, (5,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cell = 0
        return self._obs(), {}

    def _obs(self):
        return np.eye(5, dtype=np.float32)[self.cell]

    def step(self, action):
        self.cell = max(0, min(4, self.cell + (1 if action == 1 else -1)))
        done = self.cell == 4
        return self._obs(), float(done), done, False, {}


class Recent:
    """Uniform over the last `window` slots written."""

    uses_priorities = False
    uniform = False

    def __init__(self, seed, window=40):
        self.window, self.rng, self.recent = window, np.random.default_rng(seed), []

    def on_add(self, indices):
        self.recent = (self.recent + [int(i) for i in indices])[-self.window:]

    def sample(self, size, batch_size, step=0):
        picks = self.rng.integers(0, len(self.recent), batch_size)
        return np.asarray(self.recent)[picks], np.ones(batch_size, np.float32)

    def update_priorities(self, indices, priorities):
        pass

    def state_dict(self):
        return {"recent": list(self.recent), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state):
        self.recent = [int(i) for i in state["recent"]]
        self.rng.bit_generator.state = state["rng"]


gym.register("Chain-v0", entry_point=Chain, max_episode_steps=30)
dqnlib.register("sampler", "recent", Recent)
dqnlib.register("route", "at_goal", lambda: lambda transitions: transitions["terminated"])
'''


def dqnlib_cli(cwd, *args, script=False):
    command = ["dqnlib"] if script else [sys.executable, "-m", "dqnlib"]
    return subprocess.run([*command, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)  # fmt: skip


@pytest.fixture
def user_dir(tmp_path):
    (tmp_path / "chainmod.py").write_text(USER_MODULE)
    return tmp_path


@pytest.mark.long  # half a minute: the slow tier
def test_user_env_sampler_and_route_by_name_then_eval_and_resume(user_dir):
    partitions = '[{"name": "goal", "capacity": 50, "share": 4, "route": "at_goal"}]'
    train = dqnlib_cli(
        user_dir, "train", "Chain-v0", "--import", "chainmod", "--steps", "400",
        "--run-dir", "run", "--no-progress", "--set", "replay.sampler=recent",
        "--set", "replay.sampler.args.window=60", "--set", f"replay.partitions={partitions}",
        "--set", "train.learning_starts=100", "--set", "checkpoint.every_steps=200",
        "--set", "eval.every_steps=0",
    )  # fmt: skip
    assert train.returncode == 0, train.stderr
    record = json.loads((user_dir / "run" / "config.json").read_text())
    assert record["imports"] == ["chainmod"] and record["objects"] == {}
    assert record["replay"]["sampler"] == {"name": "recent", "args": {"window": 60}}
    assert record["replay"]["partitions"][0]["route"] == {"name": "at_goal", "args": {}}
    episodes = (user_dir / "run" / "episodes.csv").read_text().splitlines()
    assert "fill_goal" in episodes[0] and len(episodes) > 2

    for command in (["eval", "run"], ["train", "--resume", "run", "--steps", "600"]):
        refused = dqnlib_cli(user_dir, *command)
        assert refused.returncode == 2 and "--import chainmod" in refused.stderr
        assert "Traceback" not in refused.stderr
        done = dqnlib_cli(user_dir, *command, "--import", "chainmod", "--no-progress"
                          if command[0] == "train" else "--episodes=2")  # fmt: skip
        assert done.returncode == 0, done.stderr
    assert "resuming run from its checkpoint at env step 400" in done.stdout
    assert "done: 600 steps" in done.stdout


def _run_dir_with_env_id(tmp_path, env_id):
    run = tmp_path / "run"
    train = dqnlib_cli(
        tmp_path, "train", "CartPole-v1", "--steps", "300", "--run-dir", "run", "--no-progress",
        "--set", "checkpoint.every_steps=100", "--set", "eval.every_steps=0",
        "--set", "early_stop.threshold=null",
    )  # fmt: skip
    assert train.returncode == 0, train.stderr
    config = json.loads((run / "config.json").read_text())
    config["env_id"] = env_id
    (run / "config.json").write_text(json.dumps(config))
    payload = torch.load(run / "model.pt", weights_only=True)
    meta = json.loads(payload["meta"])
    meta["config"]["env_id"] = env_id
    payload["meta"] = json.dumps(meta)
    torch.save(payload, run / "model.pt")
    return run


@pytest.mark.parametrize(
    "script",
    [False, pytest.param(True, marks=pytest.mark.long)],  # the same check through the script
    ids=["python -m dqnlib", "dqnlib script"],
)
def test_a_module_named_in_a_run_directory_is_never_imported(tmp_path, script):
    if script and shutil.which("dqnlib") is None:
        pytest.skip("the dqnlib script is not on PATH")
    marker = tmp_path / "imported.txt"
    (tmp_path / "evil_mod.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    _run_dir_with_env_id(tmp_path, "evil_mod:CartPole-v1")
    # eval makes the env from model.pt's id; --resume first finds config.json's id changed
    # since the checkpoint. Either way the run stops with one line and nothing is imported.
    for command, why in ((["eval", "run"], "names a module to import"),
                         (["train", "--resume", "run"], "changed env_id")):  # fmt: skip
        result = dqnlib_cli(tmp_path, *command, script=script)
        assert result.returncode == 2, result.stdout + result.stderr
        assert why in result.stderr and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
        assert not marker.exists()
    config = tmp_path / "run" / "config.json"  # a new run from that config: refused too
    result = dqnlib_cli(tmp_path, "train", "--config", str(config), "--run-dir", "again",
                        script=script)  # fmt: skip
    assert result.returncode == 2 and "names a module to import" in result.stderr
    assert not marker.exists()
    assert Path(tmp_path / "run" / "model.pt").exists()  # nothing saved was removed
