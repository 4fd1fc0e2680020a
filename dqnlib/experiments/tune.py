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

from dqnlib.build import build_trainer
from dqnlib.callbacks import Callback, EvalCallback, EvalResult
from dqnlib.checkpoint import atomic_write
from dqnlib.config import ConfigError, merge, parse_override
from dqnlib.envs.make import EnvError, make_env
from dqnlib.experiments import stats
from dqnlib.experiments.space import Param, space_from_dict
from dqnlib.experiments.spec import ExperimentError
from dqnlib.presets import default_preset, preset_file, preset_overrides, resolve_config
from dqnlib.run_lock import RunLock
from dqnlib.settings import read_json_object
from dqnlib.user_modules import import_user_module

if TYPE_CHECKING:
    import optuna

    from dqnlib.loop import Trainer

OBJECTIVES = ("area", "final")
PRUNERS = ("median", "halving", "none")


@dataclass(frozen=True)
class TuneSettings:
    """What a study searches: saved as ``study.json``; a resumed study must match it."""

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
        """The config of one trial's run."""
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
        """Settings from ``to_dict()``'s form."""
        data = dict(data)
        for key in ("seeds", "overrides", "imports"):
            data[key] = tuple(data.get(key, ()))
        try:
            return cls(**data)
        except TypeError as err:
            raise ExperimentError(f"study settings: {err}") from None


class TrialReporter(Callback):
    """Reports each evaluation's mean return to the Optuna trial and stops the run once the
    pruner says so."""

    def __init__(self, trial: optuna.Trial, report: bool = True) -> None:
        self.trial = trial
        self.report = report
        self.pruned_at: int | None = None

    def on_eval(self, trainer: Trainer, result: EvalResult) -> None:
        """Report the evaluation's mean; stop the run when the pruner says so."""
        if not self.report:
            return
        self.trial.report(result.mean, result.step)
        budget_left = result.step < trainer.config.train.total_steps  # the last one completes
        if budget_left and self.trial.should_prune():
            self.pruned_at = result.step
            trainer.state.stop = True


def score(history: list[EvalResult], objective: str) -> float:
    """A run's value: its evaluation curve's mean level (``area``) or last mean (``final``)."""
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
    the mean score over seeds."""
    import optuna

    sampled = {param.key: param.suggest(trial) for param in params}
    values = []
    for index, seed in enumerate(settings.seeds):
        run_dir = study_dir / "trials" / f"trial-{trial.number}" / f"seed-{seed}"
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


def make_pruner(settings: TuneSettings) -> optuna.pruners.BasePruner:
    """The pruner the settings name, with their startup and warm-up."""
    import optuna

    warmup = int(settings.pruner_warmup * settings.steps)
    if settings.pruner == "median":
        return optuna.pruners.MedianPruner(
            n_startup_trials=settings.pruner_startup, n_warmup_steps=warmup
        )
    if settings.pruner == "halving":
        every = resolve_config(settings.env_id, settings.preset, overrides=settings.overrides)
        resource = max(warmup, every.eval.every_steps)
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=resource, reduction_factor=3)
    return optuna.pruners.NopPruner()


def _storage(study_dir: Path, jobs: int) -> Any:
    """The study's storage: the one it already has, else SQLite (one job) or the journal
    file (several jobs)."""
    import optuna

    journal, sqlite = study_dir / "journal.log", study_dir / "study.db"
    if sqlite.exists() and not journal.exists():
        if jobs > 1:
            raise ExperimentError(
                f"{sqlite} is an SQLite study, which Optuna advises against for several "
                f"processes: continue it with --jobs 1, or start a new study directory"
            )
        return optuna.storages.RDBStorage(f"sqlite:///{sqlite}")
    if journal.exists() or jobs > 1:
        backend = optuna.storages.journal.JournalFileBackend(str(journal))
        return optuna.storages.JournalStorage(backend)
    return optuna.storages.RDBStorage(f"sqlite:///{sqlite}")


def open_study(study_dir: Path, settings: TuneSettings, jobs: int, worker: int = 0) -> optuna.Study:
    """The study in ``study_dir`` (created if new), with a TPE sampler seeded per worker."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = _storage(study_dir, jobs)

    def create(sampler: optuna.samplers.BaseSampler | None) -> optuna.Study:
        return optuna.create_study(
            study_name="dqnlib",
            storage=storage,
            sampler=sampler,
            pruner=make_pruner(settings),
            direction="maximize",
            load_if_exists=True,
        )

    # a resumed study must not replay the samples of its first call: the seed moves on with
    # the trials already in it (and differs per worker)
    known = len(create(optuna.samplers.RandomSampler(0)).get_trials(deepcopy=False))
    seed = settings.sampler_seed + 1_000_003 * worker + known
    return create(optuna.samplers.TPESampler(seed=seed))


def _counted(study: optuna.Study) -> int:
    """Trials that count towards ``--trials``: finished (complete, pruned or failed), and
    running ones; a trial interrupted by a stop is retried, not counted."""
    from optuna.trial import TrialState

    return sum(
        t.state != TrialState.WAITING and not t.user_attrs.get("interrupted")
        for t in study.get_trials(deepcopy=False)
    )


def requeue_interrupted(study: optuna.Study) -> int:
    """Trials left RUNNING by a stopped study: marked failed (``interrupted``) and their
    parameters queued again. Returns how many."""
    from optuna.trial import TrialState

    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    for trial in stale:
        study._storage.set_trial_user_attr(trial._trial_id, "interrupted", True)
        study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        study.enqueue_trial(trial.params, user_attrs={"retry_of": trial.number})
    return len(stale)


def _describe(trial: optuna.trial.FrozenTrial) -> str:
    state = trial.state.name.lower()
    steps = trial.intermediate_values
    if trial.state.name == "PRUNED" and steps:
        last = max(steps)
        return f"trial {trial.number}: pruned at env step {last} (evaluation {steps[last]:.2f})"
    value = "" if trial.value is None else f", value {trial.value:.2f}"
    return f"trial {trial.number}: {state}{value}"


def work(
    study_dir: Path, trials: int, jobs: int, worker: int = 0, echo: Callable[[str], None] = print
) -> None:
    """Run trials until the study holds ``trials`` of them (one worker of ``jobs``)."""
    from dqnlib.settings import ConfigError as SettingsError

    settings = TuneSettings.from_dict(read_json_object(study_dir / "study.json", "study"))
    for module in settings.imports:  # a worker process registers the user's parts again
        import_user_module(module)
    params = settings.validate()
    study = open_study(study_dir, settings, jobs, worker)
    while _counted(study) < trials:
        study.optimize(
            lambda trial: run_trial(trial, settings, params, study_dir),
            n_trials=1,
            catch=(SettingsError, ExperimentError, ValueError),
            callbacks=[lambda _, trial: echo(_describe(trial))],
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
    """What ``tune`` left: the study and the files it wrote."""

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
    ``trials.csv``, ``importance.png`` and ``best_preset.json``."""
    if trials < 1 or jobs < 1:
        raise ExperimentError(f"trials and jobs must be >= 1, got {trials} and {jobs}")
    settings.validate()
    study_dir = Path(study_dir)
    with RunLock(study_dir, command=" ".join(sys.argv)):
        _start_settings(study_dir, settings)
        study = open_study(study_dir, settings, jobs)
        retried = requeue_interrupted(study)
        done = _counted(study)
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
        return _report(study, settings, study_dir, echo)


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
                        bar.write(_describe(trial)) if progress else echo(_describe(trial))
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


def best_preset(study: optuna.Study, settings: TuneSettings) -> dict[str, Any]:
    """The best trial as a preset file: the base preset, the shared overrides, the sampled
    values and the budget, with a ``_source`` note saying where it came from."""
    best = study.best_trial
    params = {p.key: p for p in space_from_dict(settings.space)}
    if settings.preset is not None and settings.preset.endswith(".json"):
        data = preset_file(settings.preset)
    else:
        name = settings.preset or default_preset(settings.env_id)
        data = preset_overrides(settings.env_id, name) if name else {}
    sampled = [f"{k}={json.dumps(params[k].decode(v))}" for k, v in best.params.items()]
    for text in (*settings.overrides, *sampled):
        data = merge(data, parse_override(text))
    data = merge(data, {"train": {"total_steps": settings.steps}})
    source = {
        "tuned_by": "dqnlib tune",
        "env_id": settings.env_id,
        "base_preset": settings.preset,
        "trial": best.number,
        "value": best.value,
        "objective": settings.objective,
        "seeds": list(settings.seeds),
        "trials_in_study": len(study.trials),
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    return {"_source": source, **data}


def _report(
    study: optuna.Study, settings: TuneSettings, study_dir: Path, echo: Callable[[str], None]
) -> TuneResult:
    from optuna.trial import TrialState

    files = [study_dir / "trials.csv"]
    frame = study.trials_dataframe()
    frame.to_csv(files[0], index=False)
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    counts = {s: sum(t.state == s for t in study.trials) for s in TrialState}
    echo(
        f"{counts[TrialState.COMPLETE]} complete, {counts[TrialState.PRUNED]} pruned, "
        f"{counts[TrialState.FAIL]} failed trials"
    )
    if not complete:
        return TuneResult(study, None, files)
    params = {p.key: p for p in space_from_dict(settings.space)}
    for trial in sorted(complete, key=lambda t: -(t.value or 0))[:5]:
        shown = ", ".join(f"{k}={_short(params[k].decode(v))}" for k, v in trial.params.items())
        echo(f"  {_describe(trial)}: {shown}")
    path = study_dir / "best_preset.json"
    atomic_write(path, (json.dumps(best_preset(study, settings), indent=2) + "\n").encode())
    files.append(path)
    if len(complete) >= 2:
        files.append(plot_importance(study, study_dir / "importance.png"))
    else:
        echo("  no importance plot: it needs 2 complete trials")
    echo(
        f"best: trial {study.best_trial.number} ({study.best_value:.2f}) -> {path}\n"
        f"  train it: dqnlib train {settings.env_id} --preset {path}"
    )
    return TuneResult(study, path, files)


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else json.dumps(value)


def plot_importance(study: optuna.Study, out: Path) -> Path:
    """Optuna's parameter importances (PED-ANOVA) as a bar chart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    importances = optuna.importance.get_param_importances(study)
    fig, ax = plt.subplots(figsize=(7, 0.4 * len(importances) + 1.2))
    names = list(importances)[::-1]
    ax.barh(names, [importances[n] for n in names], color="C0")
    ax.set_xlabel("importance (Optuna, PED-ANOVA; sums to 1)")
    ax.set_title(f"{len(study.trials)} trials")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


if __name__ == "__main__":  # a worker of ``tune(..., jobs=N)``
    _dir, _trials, _jobs, _worker = sys.argv[1:5]
    work(Path(_dir), int(_trials), int(_jobs), int(_worker))
