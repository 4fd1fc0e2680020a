"""A tuning study's Optuna side: its pruner, its storage in the study directory, opening
it with a seeded sampler, and the trials a stop left running."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from dqnlib.experiments.spec import ExperimentError
from dqnlib.presets import resolve_config

if TYPE_CHECKING:
    import optuna

    from dqnlib.experiments.tune_settings import TuneSettings


def make_pruner(settings: TuneSettings) -> optuna.pruners.BasePruner:
    """The pruner the settings name, with their startup and warm-up.

    Args:
        settings: The study's settings.

    Returns:
        Optuna's ``MedianPruner``, ``SuccessiveHalvingPruner`` or ``NopPruner``.
    """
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
    """The study in ``study_dir`` (created if new), with a TPE sampler seeded per worker.

    Args:
        study_dir: The study directory.
        settings: The study's settings (its pruner and sampler seed).
        jobs: The number of worker processes (several: the journal storage).
        worker: This worker's index (offsets the sampler's seed).

    Returns:
        The study.

    Raises:
        ExperimentError: If an SQLite study is opened with several jobs, or the storage
            file cannot be read (named).
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.create_study(
            study_name="dqnlib",
            storage=_storage(study_dir, jobs),
            pruner=make_pruner(settings),
            direction="maximize",
            load_if_exists=True,
        )
    except ExperimentError:
        raise
    except Exception as err:  # SQLAlchemy's or the journal's own kinds, for a bad file
        names = [p.name for p in (study_dir / "journal.log", study_dir / "study.db")]
        path = next((study_dir / n for n in names if (study_dir / n).exists()), study_dir)
        reason = " ".join(str(err).split())[:200] or type(err).__name__
        raise ExperimentError(
            f"{path} is not an Optuna storage that can be read ({reason}): move it away to "
            "start the study anew"
        ) from None
    # a resumed study must not replay the samples of its first call: the seed moves on with
    # the trials already in it (and differs per worker)
    known = len(study.get_trials(deepcopy=False))
    study.sampler = optuna.samplers.TPESampler(
        seed=settings.sampler_seed + 1_000_003 * worker + known
    )
    return study


def counted(study: optuna.Study) -> int:
    """Trials that count towards ``--trials``: finished (complete, pruned or failed), and
    running ones; a trial interrupted by a stop is retried, not counted.

    Args:
        study: The study.
    """
    from optuna.trial import TrialState

    return sum(
        t.state != TrialState.WAITING and not t.user_attrs.get("interrupted")
        for t in study.get_trials(deepcopy=False)
    )


def requeue_interrupted(study: optuna.Study) -> int:
    """Trials left RUNNING by a stopped study: marked failed (``interrupted``) and their
    parameters queued again. Returns how many.

    Args:
        study: The study.
    """
    from optuna.trial import TrialState

    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    for trial in stale:
        study._storage.set_trial_user_attr(trial._trial_id, "interrupted", True)
        study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
        study.enqueue_trial(trial.params, user_attrs={"retry_of": trial.number})
    return len(stale)
