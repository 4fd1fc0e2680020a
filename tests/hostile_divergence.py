"""Hostile cases around the divergence guard (issue 39, causes 2 and 9): the printed recovery
from a stop resumes the healthy networks, a rollback run killed and resumed is bitwise equal
to an uninterrupted one, and an absurd reward at the first step is reported."""

from __future__ import annotations

import signal
from pathlib import Path

import torch
from hostile_helpers import (
    RESUME,
    Result,
    assert_no_traceback,
    ckpt_steps,
    dqnlib,
    edit_json,
    logged_rows,
    resumed_from,
)

from dqnlib.model_io import load_model
from dqnlib.run.checkpoint import CheckpointManager

BOUND = 200.0  # divergence.margin 2 * r_max 1 / (1 - gamma 0.99): CartPole's
DIVERGING = [  # Adam at a large rate, no clipping, the target synced every update
    "--set", "agent.grad_clip_norm=null", "--set", "agent.target_update_period=1",
    "--set", "train.learning_starts=64", "--set", "train.log_every_updates=10",
    "--set", "eval.every_steps=0", "--set", "early_stop.threshold=null",
    "--set", "network.hidden_sizes=[64]", "--no-progress",
]  # fmt: skip


def _train(cwd: Path, steps: int, *extra: str, env: dict[str, str] | None = None) -> Result:
    head = ["train", "CartPole-v1", "--preset", "dqn", "--seed", "1", "--steps", str(steps)]
    return dqnlib(cwd, *head, "--run-dir", "run", *DIVERGING, *extra, env=env)


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return load_model(path)[0].state_dict()


def _max_abs_q(model_path: Path) -> float:
    """max |Q| of a model over CartPole states drawn wide of where the pole stays up."""
    generator = torch.Generator().manual_seed(0)
    states = torch.rand(4096, 4, generator=generator) * 2 - 1
    states *= torch.tensor([2.4, 3.0, 0.21, 3.0])
    with torch.no_grad():
        return float(load_model(model_path)[0](states).abs().max())


def _guard_events(run: Path) -> list[tuple[str, ...]]:
    """The guard's rows of events.csv (step, update, why, action), resume rows aside."""
    rows = logged_rows(run / "events.csv")
    columns = [rows[0].index(name) for name in ("step", "update", "why", "action")]
    return [tuple(row[i] for i in columns) for row in rows[1:] if row[0] == "divergence"]


def _stop_lower_lr_resume(cwd: Path, base: Path | None) -> None:
    """Stopped by the guard; the advice followed (agent.lr lowered, --resume): the resume
    starts from the stop's checkpoint, whose networks are the healthy snapshot model.pt
    holds, bit for bit, and ends with a finite model.pt inside the bound."""
    cwd.mkdir(parents=True)
    run = cwd / "run"
    stopped = _train(cwd, 2000, "--set", "agent.lr=3.0", "--set", "checkpoint.every_steps=200")
    assert stopped.rc == 3, stopped
    assert "lower agent.lr in config.json and run --resume" in stopped.stdout, stopped
    healthy = _weights(run / "model.pt")
    stop_step = ckpt_steps(run)[-1]
    state = CheckpointManager(run / "checkpoints").load(stop_step)
    saved = state["agent"]["q_network"]
    assert all(torch.equal(saved[k], v) for k, v in healthy.items()), "checkpoint != model.pt"
    guard = state["callbacks"][0]
    assert all(torch.equal(guard["good"]["q_network"][k], v) for k, v in healthy.items())
    edit_json(run / "config.json", "agent.lr", 1e-5)
    resumed = dqnlib(cwd, *RESUME)
    assert resumed.rc == 0, resumed
    assert_no_traceback(resumed)
    assert resumed_from(resumed) == stop_step, f"not resumed from the healthy stop\n{resumed}"
    final = _weights(run / "model.pt")
    assert all(bool(torch.isfinite(v).all()) for v in final.values()), "non-finite model.pt"
    assert _max_abs_q(run / "model.pt") < BOUND, resumed
    events = (run / "events.csv").read_text()
    assert "agent.lr 3.0 -> 1e-05" in events, events


def _rollback_killed_and_resumed(cwd: Path, base: Path | None) -> None:
    """A rollback run killed at its second checkpoint (before the guard acts) and resumed
    rolls back to the same healthy update as the uninterrupted run and ends bitwise equal."""
    cwd.mkdir(parents=True)
    (cwd / "whole").mkdir()
    (cwd / "killed").mkdir()
    settings = ("--set", "agent.lr=3.0", "--set", "divergence.action=rollback",
                "--set", "divergence.patience=20", "--set", "divergence.max_rollbacks=2",
                "--set", "checkpoint.every_steps=60", "--set", "checkpoint.keep=1")  # fmt: skip
    whole = _train(cwd / "whole", 1000, *settings)
    assert whole.rc in (0, 3), whole
    fault = {"DQNLIB_FAULT": "checkpoint.prune"}
    killed = _train(cwd / "killed", 1000, *settings, env=fault)
    assert killed.rc == -signal.SIGKILL, f"the fault point did not kill the run\n{killed}"
    assert not (cwd / "killed" / "run" / "events.csv").exists(), "killed after the guard acted"
    resumed = dqnlib(cwd / "killed", *RESUME)
    assert resumed.rc == whole.rc, resumed
    a, b = cwd / "whole" / "run", cwd / "killed" / "run"
    events = _guard_events(a)
    assert any("rolled back" in row[-1] for row in events), "the guard never rolled back"
    assert _guard_events(b) == events, "the resumed run's guard acted otherwise"
    assert logged_rows(b / "updates.csv") == logged_rows(a / "updates.csv")
    left, right = _weights(a / "model.pt"), _weights(b / "model.pt")
    assert all(torch.equal(left[k], right[k]) for k in left), "model.pt differs"


ABSURD_ENV = """
import gymnasium as gym


class AbsurdFirstReward(gym.Wrapper):
    def __init__(self, env):
        super().__init__(env)
        self.t = 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, 1e30 if self.t == 1 else reward, terminated, truncated, info


gym.register("absurd/CartPole-v1", lambda **kw: AbsurdFirstReward(gym.make("CartPole-v1")))
"""


def _absurd_first_reward(cwd: Path, base: Path | None) -> None:
    """A reward of 1e30 at the first step: reported as an event at step 1, the run goes on."""
    cwd.mkdir(parents=True)
    (cwd / "absurd_env.py").write_text(ABSURD_ENV)
    result = dqnlib(cwd, "train", "absurd/CartPole-v1", "--import", "absurd_env.py",
                    "--steps", "300", "--set", "eval.every_steps=0",
                    "--set", "early_stop.threshold=null", "--set", "train.learning_starts=400",
                    "--run-dir", "run", "--no-progress")  # fmt: skip
    assert result.rc == 0, result
    assert_no_traceback(result)
    rows = logged_rows(cwd / "run" / "events.csv")
    kind, step = rows[0].index("kind"), rows[0].index("step")
    assert [(r[kind], r[step]) for r in rows[1:]] == [("absurd_reward", "1")], rows


DIVERGENCE_SCENARIOS = {
    "divergence stop, lower agent.lr, --resume: healthy networks, model.pt finite and bounded":
        _stop_lower_lr_resume,
    "divergence rollback run killed and resumed: bitwise equal to the uninterrupted one":
        _rollback_killed_and_resumed,
    "a reward of 1e30 at the first step: an absurd_reward event, the run goes on":
        _absurd_first_reward,
}  # fmt: skip
