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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dqnlib import build_trainer
from dqnlib.config import ConfigError
from dqnlib.config.base import read_json_object
from dqnlib.envs.make import EnvError, make_env
from dqnlib.experiments import stats
from dqnlib.experiments.space import Param, space_from_dict
from dqnlib.experiments.spec import ExperimentError
from dqnlib.experiments.study import counted, open_study, requeue_interrupted
from dqnlib.experiments.tune_report import describe, report
from dqnlib.presets import resolve_config
from dqnlib.registry.imports import import_user_module
from dqnlib.run.checkpoint import atomic_write
from dqnlib.run.lock import RunLock
from dqnlib.training.callbacks import Callback, EvalCallback, EvalResult

if TYPE_CHECKING:
    import optuna

    from dqnlib.training.trainer import Trainer

OBJECTIVES = ("area", "final")
PRUNERS = ("median", "halving", "none")


@dataclass(frozen=True)
class TuneSettings:
    """What a study searches: saved as ``study.json``; a resumed study must match it.

    Args:
        env_id: The environment id.
        steps: Env steps per trial run.
        space: The search space in file form (``space_from_dict``).
        preset: The base preset (a name or ``.json`` path); None: the env's default.
        seeds: The seeds each trial trains on (the mean score is the trial's value).
        overrides: ``key=value`` overrides every trial shares.
        objective: "area" or "final".
        pruner: "median", "halving" or "none".
        pruner_startup: Trials finished before any is pruned.
        pruner_warmup: The share of the budget run before pruning, in [0, 1).
        sampler_seed: The TPE sampler's seed.
        imports: Modules the trials import.
    """

    env_id: str
    steps: int
    space: dict[str, Any]
    preset: str | None = None
    seeds: tuple[int, ...] = (0,)
    overrides: tuple[str, ...] = ()
    objective: str = "area"
    """``area``: the mean level of the evaluation curve (normalised area under it, rewarding
    fast and steady learning); ``final``: the last evaluation's mean return."""
    pruner: str = "median"
    pruner_startup: int = 2
    """Trials finished before any is pruned."""
    pruner_warmup: float = 0.25
    """Share of the budget a trial runs before it can be pruned."""
    sampler_seed: int = 0
    imports: tuple[str, ...] = ()

    def validate(self) -> list[Param]:
        """Check every setting and that each space key is a config field; the parameters."""
        if self.objective not in OBJECTIVES:
            raise ExperimentError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.pruner not in PRUNERS:
            raise ExperimentError(f"pruner must be one of {PRUNERS}, got {self.pruner!r}")
        if self.steps < 1 or self.pruner_startup < 0 or not 0 <= self.pruner_warmup < 1:
            raise ExperimentError(
                "steps must be >= 1, pruner startup >= 0 and pruner warm-up in [0, 1), got "
                f"{self.steps}, {self.pruner_startup}, {self.pruner_warmup}"
            )
        if not self.seeds:
            raise ExperimentError("give at least one seed per trial")
        params = space_from_dict(self.space)
        config = self.config(0, {})
        try:
            make_env(self.env_id, info_mask=False, **config.env_kwargs).close()
        except EnvError as err:
            raise ExperimentError(str(err)) from None
        if config.eval.every_steps == 0 or config.eval.every_steps > self.steps:
            raise ExperimentError(
                f"tuning scores the evaluation curve, but eval.every_steps is "
                f"{config.eval.every_steps} for a budget of {self.steps}: set it below the budget"
            )
        for param in params:
            value = param.choices[0] if param.kind == "categorical" else param.low
            value = int(value) if param.kind == "int" else value
            try:
                self.config(0, {param.key: value})
            except ConfigError as err:
                raise ExperimentError(f"space {param.key}: {err}") from None
        return params

    def config(self, seed: int, params: dict[str, Any]) -> Any:
        """The config of one trial's run.

        Args:
            seed: The run's seed.
            params: Sampled values by dotted config key.

        Returns:
            The resolved config.

        Raises:
            ConfigError: If the preset or a value is invalid.
        """
        sampled = [f"{key}={json.dumps(value)}" for key, value in params.items()]
        return resolve_config(
            self.env_id,
            self.preset,
            seed=seed,
            steps=self.steps,
            overrides=[*self.overrides, *sampled],
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON values (``study.json``)."""
        data = asdict(self)
        return json.loads(json.dumps(data))  # tuples as lists, as read back

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TuneSettings:
        """Settings from ``to_dict()``'s form.

        Args:
            data: What ``to_dict()`` returned.

        Returns:
            The settings.

        Raises:
            ExperimentError: If a key is unknown or missing.
        """
        data = dict(data)
        for key in ("seeds", "overrides", "imports"):
            data[key] = tuple(data.get(key, ()))
        try:
            return cls(**data)
        except TypeError as err:
            raise ExperimentError(f"study settings: {err}") from None


class TrialReporter(Callback):
    """Reports each evaluation's mean return to the Optuna trial and stops the run once the
    pruner says so.

    Args:
        trial: The Optuna trial.
        report: Whether this run reports (only a trial's first seed does).
    """

    def __init__(self, trial: optuna.Trial, report: bool = True) -> None:
        self.trial = trial
        self.report = report
        self.pruned_at: int | None = None

    def on_eval(self, trainer: Trainer, result: EvalResult) -> None:
        """Report the evaluation's mean; stop the run when the pruner says so.

        Args:
            trainer: The trainer.
            result: The evaluation.
        """
        if not self.report:
            return
        self.trial.report(result.mean, result.step)
        budget_left = result.step < trainer.config.train.total_steps  # the last one completes
        if budget_left and self.trial.should_prune():
            self.pruned_at = result.step
            trainer.state.stop = True


def score(history: list[EvalResult], objective: str) -> float:
    """A run's value: its evaluation curve's mean level (``area``) or last mean (``final``).

    Args:
        history: The run's evaluations, in order.
        objective: "area" (normalised area under the curve) or "final".

    Returns:
        The value.

    Raises:
        ExperimentError: If there is no evaluation.
    """
    if not history:
        raise ExperimentError("the run ended before its first evaluation")
    means = [r.mean for r in history]
    if objective == "final":
        return means[-1]
    return stats.normalised_area([r.step for r in history], means)


def run_trial(
    trial: optuna.Trial, settings: TuneSettings, params: list[Param], study_dir: Path
) -> float:
    """Train the trial's config on each seed (pruning on the first seed's evaluations);
    the mean score over seeds.

    Args:
        trial: The Optuna trial.
        settings: The study's settings.
        params: The search space's parameters.
        study_dir: The study directory (runs go under ``trials/trial-N/seed-S``).

    Returns:
        The mean score over the seeds.

    Raises:
        TrialPruned: If the pruner stopped the first seed's run.
    """
    import optuna

    sampled = {param.key: param.suggest(trial) for param in params}
    trial_dir = _fresh_trial_dir(trial, study_dir)
    values = []
    for index, seed in enumerate(settings.seeds):
        run_dir = trial_dir / f"seed-{seed}"
        reporter = TrialReporter(trial, report=index == 0)
        trainer = build_trainer(
            settings.config(seed, sampled), run_dir, callbacks=[reporter], progress=False
        )
        trainer.run()
        if reporter.pruned_at is not None:
            raise optuna.TrialPruned(f"pruned at env step {reporter.pruned_at}")
        evaluator = next(c for c in trainer.callbacks if isinstance(c, EvalCallback))
        values.append(score(evaluator.history, settings.objective))
    trial.set_user_attr("seed_values", values)
    return float(np.mean(values))


def _fresh_trial_dir(trial: optuna.Trial, study_dir: Path) -> Path:
    """``trials/trial-N``, empty: a directory left there by a trial of the same number that the
    storage no longer holds (a journal restored from a copy) is renamed to
    ``trial-N.replaced-K``, kept, and named in the trial's ``replaced_dir`` attribute."""
    trial_dir = study_dir / "trials" / f"trial-{trial.number}"
    if trial_dir.exists():
        kept = next(
            path
            for k in range(10_000)
            if not (path := trial_dir.with_name(f"{trial_dir.name}.replaced-{k}")).exists()
        )
        trial_dir.rename(kept)
        trial.set_user_attr("replaced_dir", str(kept.relative_to(study_dir)))
        message = f"trial {trial.number}: {trial_dir} held an older run; kept as {kept}"
        print(message, file=sys.stderr)
    return trial_dir


def work(
    study_dir: Path, trials: int, jobs: int, worker: int = 0, echo: Callable[[str], None] = print
) -> None:
    """Run trials until the study holds ``trials`` of them (one worker of ``jobs``).

    Args:
        study_dir: The study directory (its ``study.json``).
        trials: The number of trials the study should hold.
        jobs: The number of workers (the storage to use).
        worker: This worker's index.
        echo: Where each trial's line goes.
    """
    from dqnlib.config.base import ConfigError as SettingsError

    settings = TuneSettings.from_dict(read_json_object(study_dir / "study.json", "study"))
    for module in settings.imports:  # a worker process registers the user's parts again
        import_user_module(module)
    params = settings.validate()
    study = open_study(study_dir, settings, jobs, worker)
    while counted(study) < trials:
        study.optimize(
            lambda trial: run_trial(trial, settings, params, study_dir),
            n_trials=1,
            catch=(SettingsError, ExperimentError, ValueError),
            callbacks=[lambda _, trial: echo(describe(trial))],
        )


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
            _in_workers(study_dir, trials, jobs, echo, progress, study)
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
) -> None:
    """``jobs`` worker processes on the journal storage; a progress bar from the storage."""
    from tqdm import tqdm

    (study_dir / "logs").mkdir(exist_ok=True)
    procs = []
    for worker in range(jobs):
        log = open(study_dir / "logs" / f"worker-{worker}.log", "ab")  # noqa: SIM115
        command = [
            sys.executable,
            "-m",
            "dqnlib.experiments.tune",
            str(study_dir),
            str(trials),
            str(jobs),
            str(worker),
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


if __name__ == "__main__":  # a worker of ``tune(..., jobs=N)``
    _dir, _trials, _jobs, _worker = sys.argv[1:5]
    work(Path(_dir), int(_trials), int(_jobs), int(_worker))
