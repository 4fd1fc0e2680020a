"""One trial of a tuning study: its runs on each seed, pruned on the first seed's evaluation
curve and scored, and the worker loop that runs trials until the study holds enough (run as
``python -m dqnlib.experiments.tune_trials`` by ``tune(..., jobs=N)``)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dqnlib import build_trainer
from dqnlib.config.base import ConfigError, read_json_object
from dqnlib.experiments.curves import normalised_area
from dqnlib.experiments.space import Param
from dqnlib.experiments.spec import ExperimentError
from dqnlib.experiments.study import counted, open_study
from dqnlib.experiments.tune_report import describe
from dqnlib.experiments.tune_settings import TuneSettings
from dqnlib.registry.imports import import_user_module
from dqnlib.training.callbacks import Callback, EvalCallback, EvalResult

if TYPE_CHECKING:
    import optuna

    from dqnlib.training.trainer import Trainer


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
    return normalised_area([r.step for r in history], means)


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
    study_dir: Path,
    trials: int,
    jobs: int,
    worker: int = 0,
    echo: Callable[[str], None] = print,
    imports: tuple[str, ...] | None = None,
) -> None:
    """Run trials until the study holds ``trials`` of them (one worker of ``jobs``).

    Args:
        study_dir: The study directory (its ``study.json``).
        trials: The number of trials the study should hold.
        jobs: The number of workers (the storage to use).
        worker: This worker's index.
        echo: Where each trial's line goes.
        imports: The modules the command line gave with ``--import``, which a worker process
            imports again (never those study.json lists: a file imports nothing); None: in
            the process that imported them already.

    Raises:
        ExperimentError: If study.json lists other imports than ``imports``.
    """
    settings = TuneSettings.from_dict(read_json_object(study_dir / "study.json", "study"))
    if imports is not None:
        if tuple(settings.imports) != tuple(imports):
            raise ExperimentError(
                f"{study_dir / 'study.json'} lists imports {list(settings.imports)}, not the "
                f"--import modules {list(imports)} of the command line"
            )
        for module in imports:  # a worker process registers the user's parts again
            import_user_module(module)
    params = settings.validate()
    study = open_study(study_dir, settings, jobs, worker)
    while counted(study) < trials:
        study.optimize(
            lambda trial: run_trial(trial, settings, params, study_dir),
            n_trials=1,
            catch=(ConfigError, ExperimentError, ValueError),
            callbacks=[lambda _, trial: echo(describe(trial))],
        )


if __name__ == "__main__":  # a worker of ``tune(..., jobs=N)``
    _dir, _trials, _jobs, _worker, *_imports = sys.argv[1:]
    work(Path(_dir), int(_trials), int(_jobs), int(_worker), imports=tuple(_imports))
