"""Hyperparameter search with Optuna (``dqnlib tune``): TPE sampling, pruning on the
evaluation curve, a study directory that a stopped study resumes from, and the best trial
exported as a preset file.

The study directory holds ``study.json`` (the settings), ``space.json`` (the search space),
the Optuna storage (``study.db``, SQLite, with one job; ``journal.log``, Optuna's journal
file, with several: its maintainers advise against SQLite for many processes at once),
``trials/trial-N/seed-S/`` (each trial's run directories), and after each call
``trials.csv``, ``importance.png`` and ``best_preset.json``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from dqnlib.config.base import read_json_object
from dqnlib.experiments.spec import ExperimentError
from dqnlib.experiments.study import counted, open_study, requeue_interrupted
from dqnlib.experiments.tune_report import describe, report
from dqnlib.experiments.tune_settings import (  # noqa: F401  (re-exported)
    OBJECTIVES,
    PRUNERS,
    TuneSettings,
)
from dqnlib.experiments.tune_trials import (  # noqa: F401  (re-exported)
    TrialReporter,
    run_trial,
    score,
    work,
)
from dqnlib.run.checkpoint import atomic_write
from dqnlib.run.lock import RunLock

if TYPE_CHECKING:
    import optuna


def _start_settings(study_dir: Path, settings: TuneSettings) -> None:
    path = study_dir / "study.json"
    if path.is_file():
        saved = TuneSettings.from_dict(read_json_object(path, "study"))
        if saved != settings:
            changed = [k for k, v in settings.to_dict().items() if saved.to_dict()[k] != v]
            raise ExperimentError(
                f"{study_dir} is a study with other settings ({', '.join(changed)} differ): "
                f"resume it with the same ones, or use a new study directory"
            )
        return
    atomic_write(path, (json.dumps(settings.to_dict(), indent=2) + "\n").encode())
    atomic_write(study_dir / "space.json", (json.dumps(settings.space, indent=2) + "\n").encode())


@dataclass
class TuneResult:
    """What ``tune`` left: the study and the files it wrote.

    Args:
        study: The Optuna study.
        best_preset: The best trial's preset file, or None without a complete trial.
        files: The files written.
    """

    study: optuna.Study
    best_preset: Path | None
    files: list[Path] = field(default_factory=list)


def tune(
    settings: TuneSettings,
    study_dir: str | Path,
    trials: int,
    *,
    jobs: int = 1,
    echo: Callable[[str], None] = print,
    progress: bool = True,
) -> TuneResult:
    """Run (or resume) the study in ``study_dir`` until it holds ``trials`` trials, then write
    ``trials.csv``, ``importance.png`` and ``best_preset.json``.

    Args:
        settings: The study's settings (a resumed study must match its ``study.json``).
        study_dir: The study directory (created, locked while it runs).
        trials: The number of trials the study should hold (>= 1).
        jobs: Worker processes (>= 1; several use the journal storage).
        echo: Where progress lines go.
        progress: Whether to show a progress bar.

    Returns:
        The study, the best preset's path and the files written.

    Raises:
        ExperimentError: If ``trials`` or ``jobs`` < 1, the settings are invalid or differ from the
            saved ones, or a worker fails.
        RunLockedError: If another process holds the study directory.
    """
    if trials < 1 or jobs < 1:
        raise ExperimentError(f"trials and jobs must be >= 1, got {trials} and {jobs}")
    settings.validate()
    study_dir = Path(study_dir)
    with RunLock(study_dir, command=" ".join(sys.argv)):
        _start_settings(study_dir, settings)
        study = open_study(study_dir, settings, jobs)
        retried = requeue_interrupted(study)
        done = counted(study)
        echo(
            f"study {study_dir}: {done} trials done"
            + (f", {retried} interrupted trial(s) queued again" if retried else "")
            + f"; running to {trials} with {jobs} job{'s' if jobs > 1 else ''}"
        )
        if jobs == 1:
            _in_process(study_dir, trials, echo, progress, done)
        else:
            _in_workers(study_dir, trials, jobs, echo, progress, study, settings.imports)
        study = open_study(study_dir, settings, jobs)
        best, files = report(study, settings, study_dir, echo)
        return TuneResult(study, best, files)


def _in_process(
    study_dir: Path, trials: int, echo: Callable[[str], None], progress: bool, done: int
) -> None:
    from tqdm import tqdm

    with tqdm(
        total=trials,
        initial=min(done, trials),
        desc="trials",
        disable=not progress,
        file=sys.stderr,
    ) as bar:

        def line(text: str) -> None:
            bar.update(1)
            bar.write(text) if progress else echo(text)

        work(study_dir, trials, 1, 0, line)


def _in_workers(
    study_dir: Path,
    trials: int,
    jobs: int,
    echo: Callable[[str], None],
    progress: bool,
    study: optuna.Study,
    imports: tuple[str, ...],
) -> None:
    """``jobs`` worker processes on the journal storage (each given the command line's
    ``imports``); a progress bar from the storage."""
    from tqdm import tqdm

    (study_dir / "logs").mkdir(exist_ok=True)
    procs = []
    for worker in range(jobs):
        log = open(study_dir / "logs" / f"worker-{worker}.log", "ab")  # noqa: SIM115
        command = [
            sys.executable,
            "-m",
            "dqnlib.experiments.tune_trials",
            str(study_dir),
            str(trials),
            str(jobs),
            str(worker),
            *imports,  # the command line's --import, never study.json's
        ]
        procs.append(
            (
                subprocess.Popen(
                    command,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                    env={**os.environ, "PYTHONUNBUFFERED": "1"},
                ),
                log,
            )
        )
    shown: set[int] = set()
    try:
        with tqdm(total=trials, desc="trials", disable=not progress, file=sys.stderr) as bar:
            while True:
                finished = [
                    t
                    for t in study.get_trials(deepcopy=False)
                    if t.state.is_finished() and not t.user_attrs.get("interrupted")
                ]
                for trial in finished:
                    if trial.number not in shown:
                        shown.add(trial.number)
                        bar.update(1)
                        bar.write(describe(trial)) if progress else echo(describe(trial))
                if all(p.poll() is not None for p, _ in procs):
                    break
                time.sleep(0.5)
    finally:
        for proc, log in procs:
            if proc.poll() is None:
                proc.terminate()
                proc.wait()
            log.close()
    failed = [w for w, (p, _) in enumerate(procs) if p.returncode != 0]
    if failed:
        raise ExperimentError(f"tuning worker(s) {failed} failed: see {study_dir / 'logs'}")
