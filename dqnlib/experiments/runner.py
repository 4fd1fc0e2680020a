"""Running an experiment: one ``dqnlib train`` process per run, ``jobs`` at a time, resumable.

The experiment directory holds ``experiment.json`` (the spec), ``runs/ENV/CONDITION/seed-S/``
(one run directory each, as ``dqnlib train`` writes it, plus ``run.json``: what it was asked
to be, and ``done.json`` once it finished) and ``logs/`` (each run's output). Running it again
skips finished runs, resumes broken ones from their newest checkpoint, and starts a run that
broke before its first checkpoint afresh (its partial directory is moved to ``discarded/``).
Each run is its own process with its own torch threads (``torch_threads``, 1 by default), so
``jobs`` runs on as many cores do not fight.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Literal

from dqnlib.config.base import read_json_object
from dqnlib.experiments.children import die_with_parent
from dqnlib.experiments.spec import ExperimentError, ExperimentSpec, RunSpec, spec_from_dict
from dqnlib.run.checkpoint import atomic_write
from dqnlib.run.lock import RunLock

if TYPE_CHECKING:
    from dqnlib.experiments.ray_jobs import RayLauncher, RayProcess

SPEC_FILE = "experiment.json"
EXIT_DIVERGED = 3  # dqnlib train's code for a run the divergence guard stopped: still a result

Status = Literal["finished", "diverged", "failed", "skipped"]


@dataclass(frozen=True)
class RunResult:
    """How one run of an experiment ended in this call.

    Args:
        run: The run.
        status: "finished", "diverged" (stopped by the divergence guard: still a result), "failed"
            or "skipped" (finished earlier).
        seconds: Wall-clock seconds it trained in this call.
        message: The last evaluation, or why it failed.
    """

    run: RunSpec
    status: Status
    seconds: float = 0.0
    message: str = ""


def run_dir_of(exp_dir: Path, run: RunSpec) -> Path:
    """Where ``run`` lives in the experiment directory.

    Args:
        exp_dir: The experiment directory.
        run: The run.

    Returns:
        ``exp_dir/runs/ENV/CONDITION/seed-S``.
    """
    return exp_dir / "runs" / run.key


def is_finished(run_dir: Path) -> bool:
    """Whether the run completed (its ``done.json`` exists).

    Args:
        run_dir: The run's directory.
    """
    return (run_dir / "done.json").is_file()


def _merge(old: ExperimentSpec, new: ExperimentSpec) -> ExperimentSpec:
    """``old`` with ``new``'s extra envs, seeds and conditions; anything that would change a
    run already defined raises ``ExperimentError``."""
    for field in ("name", "steps", "overrides", "imports"):
        if getattr(old, field) != getattr(new, field):
            raise ExperimentError(
                f"the experiment directory was made with {field} = {getattr(old, field)!r}, "
                f"this one has {getattr(new, field)!r}: use a new experiment directory"
            )
    known = {c.name: c for c in old.conditions}
    for condition in new.conditions:
        if condition.name in known and known[condition.name] != condition:
            raise ExperimentError(
                f"condition {condition.name!r} is defined differently in the experiment "
                f"directory ({known[condition.name]}): rename the new one"
            )
    conditions = (*old.conditions, *(c for c in new.conditions if c.name not in known))
    envs = (*old.envs, *(e for e in new.envs if e not in old.envs))
    seeds = (*old.seeds, *(s for s in new.seeds if s not in old.seeds))
    return ExperimentSpec(old.name, envs, conditions, seeds, old.steps, old.overrides, old.imports)


def load_experiment(exp_dir: str | Path) -> ExperimentSpec:
    """The spec saved in an experiment directory.

    Args:
        exp_dir: The experiment directory.

    Returns:
        The spec of its ``experiment.json``.

    Raises:
        ExperimentError: If there is no ``experiment.json`` or it is invalid.
    """
    path = Path(exp_dir) / SPEC_FILE
    if not path.is_file():
        raise ExperimentError(f"{exp_dir} is not an experiment directory (no {SPEC_FILE})")
    return spec_from_dict(read_json_object(path, "experiment"), source=str(path))


def prepare(spec: ExperimentSpec, exp_dir: str | Path, *, validate: bool = True) -> ExperimentSpec:
    """Write (or extend) the experiment directory's spec; returns the spec that now holds.

    Args:
        spec: The spec.
        exp_dir: The experiment directory (created if missing).
        validate: Whether to check the spec first (``ExperimentSpec.validate``).

    Returns:
        The saved spec merged with ``spec`` (new envs, seeds and conditions added).

    Raises:
        ExperimentError: If the spec is invalid, or would change a run already defined there.
    """
    if validate:
        spec.validate()
    exp_dir = Path(exp_dir)
    if (exp_dir / SPEC_FILE).is_file():
        spec = _merge(load_experiment(exp_dir), spec)
    exp_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(exp_dir / SPEC_FILE, (json.dumps(spec.to_dict(), indent=2) + "\n").encode())
    return spec


def _check_identity(run_dir: Path, run: RunSpec) -> None:
    path = run_dir / "run.json"
    if path.is_file() and read_json_object(path, "run identity") != run.identity():
        raise ExperimentError(
            f"{run_dir} holds a different run ({path} does not match {run.key}): move it away"
        )


def _has_checkpoint(run_dir: Path) -> bool:
    return any((run_dir / "checkpoints").glob("ckpt-*.pt"))


def _command(run: RunSpec, run_dir: Path, exp_dir: Path, python: str) -> list[str]:
    """``dqnlib train`` for this run: a resume when it has a checkpoint, else a fresh start
    (a partial directory without a checkpoint is moved to ``discarded/`` first)."""
    base = [python, "-m", "dqnlib", "train"]
    if _has_checkpoint(run_dir):
        return [*base, "--resume", str(run_dir), *(f"--import={m}" for m in run.imports)]
    if run_dir.exists() and any(p.name != "run.json" for p in run_dir.iterdir()):
        target = exp_dir / "discarded" / f"{run.key.replace('/', '__')}-{time.time_ns()}"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(run_dir), target)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(run_dir / "run.json", json.dumps(run.identity()).encode())
    return [*base, *run.train_args(), "--run-dir", str(run_dir)]


@contextmanager
def _deferred_interrupt() -> Iterator[threading.Event]:
    """While the experiment runs, Ctrl-C (SIGINT) sets the event the loop checks instead of
    raising wherever it lands: raised in an at-fork hook while a run's process started, the
    KeyboardInterrupt was swallowed ("Exception ignored") and the Ctrl-C lost, so the
    experiment trained on to the end. Off the main thread, or where SIGINT is ignored (a
    process started in the background or under nohup), nothing changes."""
    event = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    if not main or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield event
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: event.set())
    try:
        yield event
    finally:
        signal.signal(signal.SIGINT, previous)


def _last_line(log: Path) -> str:
    try:
        lines = [line for line in log.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return ""
    return lines[-1].strip() if lines else ""


def _final_eval(run_dir: Path) -> str:
    import pandas as pd

    path = run_dir / "eval.csv"
    try:
        evals = pd.read_csv(path)
    except (OSError, ValueError):
        return ""
    if evals.empty:
        return ""
    last = evals.iloc[-1]
    return f", last evaluation {last['mean_return']:.1f} at step {int(last['step'])}"


@dataclass
class _Job:
    run: RunSpec
    run_dir: Path
    log: Path
    process: subprocess.Popen[bytes] | RayProcess
    handle: IO[bytes]
    started: float


def _finish(job: _Job, code: int, exp_dir: Path) -> RunResult:
    job.handle.close()
    seconds = time.monotonic() - job.started
    if code in (0, EXIT_DIVERGED):
        done = {
            **job.run.identity(),
            "exit_code": code,
            "seconds_this_call": seconds,
            "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        atomic_write(job.run_dir / "done.json", json.dumps(done).encode())
        status: Status = "finished" if code == 0 else "diverged"
        return RunResult(job.run, status, seconds, _final_eval(job.run_dir).lstrip(", "))
    message = f"exit code {code}: {_last_line(job.log)} (log: {job.log.relative_to(exp_dir)})"
    return RunResult(job.run, "failed", seconds, message)


def run_experiment(
    spec: ExperimentSpec,
    exp_dir: str | Path,
    *,
    jobs: int = 1,
    only: Sequence[str] = (),
    echo: Callable[[str], None] = print,
    python: str = sys.executable,
    ray: str | None = None,
) -> list[RunResult]:
    """Train every run of ``spec`` in ``exp_dir`` not yet finished, ``jobs`` at a time
    (``only``: just the runs of these conditions), as child processes or (``ray``) as Ray
    tasks.

    Returns one ``RunResult`` per run, in the spec's order. Prints a line as each run starts
    and ends. On ``KeyboardInterrupt`` the running trainings are stopped (their checkpoints
    stay) and the interrupt is raised again: the same call later carries on.

    Args:
        spec: The experiment.
        exp_dir: The experiment directory (created, locked while it runs).
        jobs: Runs trained at the same time (>= 1).
        only: Condition names to train; empty: all.
        echo: Where progress lines go.
        python: The Python interpreter that runs ``dqnlib train``.
        ray: None: child processes of this one; ``local``: tasks on a local Ray (files
            under ``exp_dir/ray`` or a short temp path); ``auto`` or a ``ray://`` URL: tasks
            on that cluster (``exp_dir`` must be on storage every node sees). Needs the
            distributed extra.

    Returns:
        One result per run.

    Raises:
        ExperimentError: If ``jobs`` < 1, the spec is invalid or changes a defined run, a condition
            of ``only`` is unknown, or a run directory holds another run.
        RunLockedError: If another process holds the experiment directory.
    """
    if jobs < 1:
        raise ExperimentError(f"jobs must be >= 1, got {jobs}")
    exp_dir = Path(exp_dir)
    spec.validate()  # before the lock makes the directory: a bad spec leaves nothing behind
    with RunLock(exp_dir, command=" ".join(sys.argv)):
        spec = prepare(spec, exp_dir, validate=False)
        unknown = sorted(set(only) - {c.name for c in spec.conditions})
        if unknown:
            names = ", ".join(c.name for c in spec.conditions)
            raise ExperimentError(f"no condition {unknown} in the experiment; it has: {names}")
        runs = [r for r in spec.runs() if not only or r.condition.name in only]
        results: dict[str, RunResult] = {}
        pending = []
        for run in runs:
            run_dir = run_dir_of(exp_dir, run)
            _check_identity(run_dir, run)
            if is_finished(run_dir):
                results[run.key] = RunResult(run, "skipped", message="finished earlier")
            else:
                pending.append(run)
        total = len(runs)
        echo(
            f"experiment {spec.name}: {total} runs, {total - len(pending)} finished earlier, "
            f"{len(pending)} to train with {jobs} job{'s' if jobs > 1 else ''} -> {exp_dir}"
        )
        running: list[_Job] = []
        launcher = _ray_launcher(ray, exp_dir, jobs) if ray is not None and pending else None
        if launcher is not None:
            echo(f"  on Ray: {launcher.describe()}")
        try:
            with _deferred_interrupt() as interrupted:
                while pending or running:
                    while pending and len(running) < jobs:
                        running.append(_launch(pending.pop(0), exp_dir, python, echo, launcher))
                    time.sleep(0.1)
                    if interrupted.is_set():
                        raise KeyboardInterrupt
                    for job in [j for j in running if j.process.poll() is not None]:
                        running.remove(job)
                        result = _finish(job, int(job.process.returncode), exp_dir)
                        results[job.run.key] = result
                        done = sum(r.status != "skipped" for r in results.values())
                        echo(
                            f"[{done}/{len(pending) + len(running) + done}] {job.run.key}: "
                            f"{result.status} in {result.seconds:.0f} s"
                            + (f", {result.message}" if result.message else "")
                        )
        except BaseException:
            _stop(running)
            raise
        finally:
            if launcher is not None:
                launcher.close()
    return [results[run.key] for run in runs]


def _ray_launcher(ray: str, exp_dir: Path, jobs: int) -> RayLauncher:
    from dqnlib.distributed.ray_session import ray_available

    if not ray_available():
        raise ExperimentError("running on Ray needs Ray: pip install 'dqnlib[distributed]'")
    from dqnlib.experiments.ray_jobs import RayLauncher

    return RayLauncher(None if ray == "local" else ray, exp_dir, jobs)


def _launch(
    run: RunSpec,
    exp_dir: Path,
    python: str,
    echo: Callable[[str], None],
    launcher: RayLauncher | None = None,
) -> _Job:
    run_dir = run_dir_of(exp_dir, run)
    command = _command(run, run_dir, exp_dir, python)
    log = exp_dir / "logs" / f"{run.key.replace('/', '__')}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    handle = open(log, "ab")  # noqa: SIM115 (closed when the job ends)
    handle.write(f"$ {shlex.join(command)}\n".encode())
    handle.flush()
    process: subprocess.Popen[bytes] | RayProcess
    if launcher is not None:
        process = launcher.start(command, log, {"PYTHONUNBUFFERED": "1"})
    else:
        process = subprocess.Popen(
            command,
            stdout=handle,
            stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            stdin=subprocess.DEVNULL,
            preexec_fn=die_with_parent,
        )
    echo(f"  start {run.key}" + (" (resuming)" if "--resume" in command else ""))
    return _Job(run, run_dir, log, process, handle, time.monotonic())


def _stop(running: list[_Job]) -> None:
    """Stop every running training (SIGTERM, then SIGKILL after 10 s)."""
    for job in running:
        if job.process.poll() is None:
            job.process.terminate()
    deadline = time.monotonic() + 10
    for job in running:
        try:
            job.process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            job.process.kill()
            job.process.wait()
        job.handle.close()
