"""The allowed hostile-input cases: continuations that must succeed and keep every row."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from hostile_cases import (
    EVAL,
)
from hostile_divergence import DIVERGENCE_SCENARIOS
from hostile_helpers import (
    MARKER,
    RESUME,
    SEED,
    assert_episodes_once,
    assert_no_traceback,
    assert_one_line_error,
    assert_rows_kept,
    assert_untouched_outside,
    changed,
    child_env,
    ckpt_path,
    ckpt_steps,
    dqnlib,
    edit_json,
    logged_rows,
    poison_checkpoint,
    resumed_from,
    rows_until,
    train_new,
    tree,
)


# --------------------------------------------------------------------------- allowed cases
def _copy_base(cwd: Path, base: Path, name: str = "run") -> Path:
    cwd.mkdir(parents=True)
    shutil.copytree(base, cwd / name)
    return cwd / name


def _plot_output_without_suffix(cwd: Path, base: Path) -> None:
    _copy_base(cwd, base, "runs/base")
    before, _ = tree(cwd)
    result = dqnlib(cwd, "plot", "runs/base", "-o", "runs/base")
    assert result.rc == 0, result
    assert_no_traceback(result)
    assert (cwd / "runs" / "base.png").is_file(), result
    assert "wrote runs/base.png" in result.stdout.splitlines(), result
    after, _ = tree(cwd)
    assert changed(before, after) == ["runs/base.png"], result


def _eval_of_the_trained_run(cwd: Path, base: Path) -> None:
    _copy_base(cwd, base)
    before, _ = tree(cwd)
    result = dqnlib(cwd, *EVAL)
    assert result.rc == 0, result
    assert "mean return" in result.stdout, result
    assert changed(before, tree(cwd)[0]) == [], result


def _resume_steps_then_crash_then_resume(cwd: Path, base: Path) -> None:
    run = _copy_base(cwd, base)
    old = logged_rows(run / "episodes.csv")
    newest = ckpt_steps(run)[-1]
    before, _ = tree(cwd)
    # The kill lands in the first pruning of the resumed run, right after its first checkpoint.
    crashed = dqnlib(cwd, *RESUME, "--steps", "600", env={"DQNLIB_FAULT": "checkpoint.prune"})
    assert crashed.rc == -signal.SIGKILL, f"the fault point did not kill the run\n{crashed}"
    assert newest < ckpt_steps(run)[-1] < 600, crashed
    resumed = dqnlib(cwd, *RESUME)
    assert resumed.rc == 0, resumed
    assert "done: 600 steps" in resumed.stdout, f"the --steps 600 target was lost\n{resumed}"
    assert json.loads((run / "config.json").read_text())["train"]["total_steps"] == 600
    assert_episodes_once(run)
    assert_rows_kept(old, run / "episodes.csv")
    assert_untouched_outside(before, tree(cwd)[0], "run")


def _resume_after_lr_change(cwd: Path, base: Path) -> None:
    run = _copy_base(cwd, base)
    old_lr = edit_json(run / "config.json", "agent.lr", 0.0005)
    before, _ = tree(cwd)
    newest = ckpt_steps(run)[-1]  # rows after it are replayed, with the new learning rate
    old = {name: rows_until(logged_rows(run / f"{name}.csv"), newest)
           for name in ("episodes", "updates")}  # fmt: skip
    result = dqnlib(cwd, *RESUME, "--steps", "600")
    assert result.rc == 0, f"a changed learning rate must be allowed\n{result}"
    assert_no_traceback(result)
    assert "done: 600 steps" in result.stdout, result
    events = (run / "events.csv").read_text() if (run / "events.csv").exists() else ""
    assert "agent.lr" in events and str(old_lr) in events and "0.0005" in events, (
        f"the change is not recorded as an event: {events!r}\n{result}"
    )
    for name, rows in old.items():
        assert_rows_kept(rows, run / f"{name}.csv")
    assert_episodes_once(run)
    assert_untouched_outside(before, tree(cwd)[0], "run")


def _newest_checkpoint_bad(manifest: str) -> Callable[[Path, Path], None]:
    """The newest checkpoint is a pickle: it is refused (never unpickled), the one before it
    is used, and every row logged before is reproduced (resume is exact with one env)."""

    def scenario(cwd: Path, base: Path) -> None:
        run = _copy_base(cwd, base)
        steps = ckpt_steps(run)
        poison_checkpoint(run, steps[-1], manifest)
        old = logged_rows(run / "episodes.csv")
        before, _ = tree(cwd)
        result = dqnlib(cwd, *RESUME, "--steps", "600")
        assert not (cwd / MARKER).exists(), f"a pickle in a checkpoint was executed\n{result}"
        assert result.rc == 0, result
        assert_no_traceback(result)
        assert resumed_from(result) == steps[-2], result
        assert_rows_kept(old, run / "episodes.csv")
        assert_episodes_once(run)
        assert_untouched_outside(before, tree(cwd)[0], "run")

    return scenario


def _renamed_checkpoint(cwd: Path, base: Path) -> None:
    run = _copy_base(cwd, base)
    steps = ckpt_steps(run)
    for suffix in (".pt", ".json"):
        ckpt_path(run, steps[-1], suffix).rename(ckpt_path(run, 999, suffix))
    before, _ = tree(cwd)
    result = dqnlib(cwd, *RESUME, "--steps", "600")
    assert result.rc == 0, result
    assert_no_traceback(result)
    assert resumed_from(result) == steps[-2], f"not resumed from the real newest\n{result}"
    assert_episodes_once(run)
    assert_untouched_outside(before, tree(cwd)[0], "run")


def _top_seed_with_evaluation(cwd: Path, base: Path) -> None:
    """The largest 32-bit seed with evaluation on: the evaluation env's derived seed
    (seed + 1,000,000) passes 2**32. Refused naming the seed, or trained: never a traceback."""
    cwd.mkdir(parents=True)
    result = dqnlib(cwd, *train_new("--set", "eval.every_steps=200", "--set", "eval.episodes=1",
                                    seed=2**32 - 1, steps=200))  # fmt: skip
    if result.rc == 2:
        assert_one_line_error(result, "train", "seed")
    else:
        assert result.rc == 0, result
        assert_no_traceback(result)


def _two_processes_on_one_run_dir(cwd: Path, base: Path) -> None:
    """A second ``train --run-dir R`` and a ``train --resume R`` while a first run holds R's
    lock: both refused naming its pid (and ``unlock`` too); after a SIGKILL of the first,
    ``unlock`` removes the stale lock and a resume continues the run."""
    cwd.mkdir(parents=True)
    run = cwd / "run"
    first = subprocess.Popen(
        [sys.executable, "-m", "dqnlib", *train_new(steps=20000)], cwd=cwd, env=child_env(),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 180
        holder: dict = {}
        while time.monotonic() < deadline and first.poll() is None:
            try:
                holder = json.loads((run / ".lock").read_text())
            except (OSError, ValueError):
                holder = {}
            if holder.get("pid") == first.pid and ckpt_steps(run):
                break  # locked, config.json written, and a checkpoint to resume from
            time.sleep(0.05)
        assert first.poll() is None, f"the first run ended early: {first.stderr.read()}"
        assert holder.get("pid") == first.pid, f"no lock naming pid {first.pid}: {holder}"
        config = (run / "config.json").read_bytes()
        os.kill(first.pid, signal.SIGSTOP)  # it only has to hold the lock now: it cannot end
        contenders = [train_new(seed=2), RESUME, ["unlock", "run"], ["unlock", "--force", "run"]]
        with ThreadPoolExecutor(4) as pool:  # the contenders, all at once
            second, resume, unlock, forced = pool.map(lambda a: dqnlib(cwd, *a), contenders)
        assert_one_line_error(second, "train", f"pid {first.pid}")
        assert_one_line_error(resume, "train", f"pid {first.pid}")
        assert_one_line_error(unlock, "unlock", f"pid {first.pid}")
        assert_one_line_error(forced, "unlock", f"pid {first.pid}", "--force does not break")
        assert (run / "config.json").read_bytes() == config
        assert first.poll() is None, "the first run did not survive the second processes"
    finally:
        first.kill()
        first.wait()
    assert (run / ".lock").exists(), "SIGKILL should leave the lock file behind"
    unlock = dqnlib(cwd, "unlock", "run")
    assert unlock.rc == 0, unlock
    assert not (run / ".lock").exists(), unlock
    target = ckpt_steps(run)[-1] + 100
    resumed = dqnlib(cwd, *RESUME, "--steps", str(target))
    assert resumed.rc == 0, resumed
    assert f"done: {target} steps" in resumed.stdout, resumed
    assert not (run / ".lock").exists(), "the lock outlived its process"
    assert json.loads((run / "config.json").read_text())["seed"] == SEED
    assert_episodes_once(run)


SCENARIOS: dict[str, Callable[[Path, Path], None]] = {
    "lock: a 2nd train, a resume, unlock --force refused naming the holder; unlock after a kill":
        _two_processes_on_one_run_dir,
    "eval of the trained run works": _eval_of_the_trained_run,
    "plot -o runs/base prints runs/base.png": _plot_output_without_suffix,
    "--resume --steps 600, crash, plain --resume reaches 600": _resume_steps_then_crash_then_resume,
    "--resume after agent.lr change is allowed and recorded": _resume_after_lr_change,
    "newest checkpoint a pickle (manifest matching): previous one used":
        _newest_checkpoint_bad("match"),
    "checkpoint renamed to a higher step: refused, previous one used": _renamed_checkpoint,
    "--seed 2**32-1 with evaluation (derived seeds)": _top_seed_with_evaluation,
    **DIVERGENCE_SCENARIOS,
}  # fmt: skip


WITHOUT_BASE = {name for name, fn in SCENARIOS.items()
                if fn in (_two_processes_on_one_run_dir, _top_seed_with_evaluation,
                          *DIVERGENCE_SCENARIOS.values())}  # fmt: skip


SLOW_TIER = {
    # variants of a check a case in the README's command already makes (the same refusal
    # through another file, spelling or entry point), and the two divergence runs (about a
    # minute of CPU): the slow tier runs them
    "--set non-number", "--set wrong type", "agent.lr=1e999", "--seed 2**32+1",
    *(f"--resume with {rel} a symlink out of the run (issue 39)"
      for rel in ("episodes.png", "summary.json", "model.pt", "model_best.pt", "updates.csv",
                  "events.csv", "eval.csv", "throughput.csv")),
    "--resume after replay.capacity 50000 -> 12345", "--resume after train.num_envs 1 -> 2",
    "--resume, every checkpoint a pickle, manifest stale",
    "--resume, every checkpoint a pickle, no manifest",
    "--resume, config.json env id imports a module (dqnlib script)",
    "eval, model.pt env id imports a module (dqnlib script)",
    "eval of a zero-byte model.pt",
    "eval of a model.pt holding a whole nn.Module (torch.save(model))",
    *(name for name in DIVERGENCE_SCENARIOS if name.startswith("divergence")),
}  # fmt: skip
