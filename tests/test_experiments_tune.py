"""``dqnlib tune``: a study that prunes, stops, resumes from its storage and exports a preset
that trains as the best trial did."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from learning_seeds import seed

optuna = pytest.importorskip("optuna")

from dqnlib.cli import main  # noqa: E402
from dqnlib.experiments.space import default_space, space_from_dict  # noqa: E402
from dqnlib.experiments.spec import ExperimentError  # noqa: E402
from dqnlib.experiments.study import open_study  # noqa: E402
from dqnlib.experiments.tune import TuneSettings, tune  # noqa: E402
from dqnlib.experiments.tune_trials import work  # noqa: E402
from dqnlib.presets import resolve_config  # noqa: E402
from dqnlib.run.resume import load_config  # noqa: E402

FIXED = (
    "network.hidden_sizes=[32]",
    "train.learning_starts=100",
    "eval.every_steps=250",
    "eval.episodes=3",
    "early_stop.threshold=null",
    "checkpoint.every_steps=0",
)
GOOD, USELESS = 3e-3, 1e-9


def _settings(**changes) -> TuneSettings:
    space = {
        "agent.lr": {"type": "categorical", "choices": [GOOD, USELESS]},
        "train.batch_size": {"type": "categorical", "choices": [32, 64]},
    }
    base = {
        "env_id": "CartPole-v1",
        "steps": 1500,
        "space": space,
        "preset": "ddqn",
        "seeds": (seed(0),),
        "overrides": FIXED,
        "pruner_startup": 1,
        "pruner_warmup": 0.3,
    }
    return TuneSettings(**{**base, **changes})


@pytest.mark.slow
@pytest.mark.learning
def test_a_study_prunes_stops_resumes_and_exports_a_preset_that_trains(tmp_path, capsys):
    settings = _settings()
    study_dir = tmp_path / "study"
    study_dir.mkdir()
    (study_dir / "study.json").write_text(json.dumps(settings.to_dict()))
    study = open_study(study_dir, settings, jobs=1)
    # a learning trial first (the pruner's startup), then one whose lr cannot learn
    study.enqueue_trial({"agent.lr": GOOD, "train.batch_size": 64})
    study.enqueue_trial({"agent.lr": USELESS, "train.batch_size": 64})
    first = tune(settings, study_dir, 2, progress=False)
    states = [t.state.name for t in first.study.trials]
    assert states == ["COMPLETE", "PRUNED"], states
    assert max(first.study.trials[1].intermediate_values) < settings.steps
    finished = {t.number: t.datetime_complete for t in first.study.trials}
    capsys.readouterr()  # what the second tune prints is asserted below, not this one's

    # a stop in the middle of a trial leaves it RUNNING in the storage: it is retried
    stale = open_study(study_dir, settings, jobs=1).ask()
    stale_params = {
        "agent.lr": stale.suggest_categorical("agent.lr", [GOOD, USELESS]),
        "train.batch_size": stale.suggest_categorical("train.batch_size", [32, 64]),
    }
    second = tune(settings, study_dir, 4, progress=False)
    out = capsys.readouterr().out
    assert "2 trials done, 1 interrupted trial(s) queued again" in out
    trials = second.study.trials
    assert {t.number: t.datetime_complete for t in trials[:2]} == finished  # not rerun
    assert (
        trials[stale.number].user_attrs["interrupted"] and trials[stale.number].state.name == "FAIL"
    )
    retry = next(t for t in trials if t.user_attrs.get("retry_of") == stale.number)
    assert retry.params == stale_params
    counted = [t for t in trials if not t.user_attrs.get("interrupted")]
    assert len(counted) == 4 and sum(t.state.name == "PRUNED" for t in trials) >= 1

    # the exported preset resolves to the config the best trial trained with
    best = second.study.best_trial
    preset = json.loads(second.best_preset.read_text())
    assert preset["_source"]["trial"] == best.number and preset["_source"]["value"] == best.value
    ran = load_config(study_dir / "trials" / f"trial-{best.number}" / f"seed-{seed(0)}").to_dict()
    again = resolve_config("CartPole-v1", str(second.best_preset), seed=seed(0)).to_dict()
    for record in (ran, again):
        record.pop("objects")
        record["train"].pop("vector")
    assert ran == again
    complete = sum(t.state.name == "COMPLETE" for t in trials)
    assert (study_dir / "importance.png").is_file() == (complete >= 2)
    assert (complete >= 2) != ("no importance plot: it needs 2 complete trials" in out)
    assert len(pd.read_csv(study_dir / "trials.csv")) == len(trials)
    run_dir = tmp_path / "from-preset"
    assert (
        main(
            [
                "train",
                "CartPole-v1",
                "--preset",
                str(second.best_preset),
                "--steps",
                "300",
                "--run-dir",
                str(run_dir),
                "--no-progress",
            ]
        )
        == 0
    )
    assert (run_dir / "model.pt").is_file()


@pytest.mark.slow
def test_two_jobs_share_a_journal_storage(tmp_path):
    settings = _settings(steps=750, pruner="none")
    result = tune(settings, tmp_path / "study", 3, jobs=2, progress=False)
    assert (tmp_path / "study" / "journal.log").is_file()
    assert not (tmp_path / "study" / "study.db").exists()
    assert sum(t.state.name == "COMPLETE" for t in result.study.trials) >= 3
    with pytest.raises(ExperimentError, match="other settings"):
        tune(_settings(steps=800), tmp_path / "study", 3)


def test_an_sqlite_study_is_not_continued_by_several_processes(tmp_path):
    (tmp_path / "study.db").write_bytes(b"")
    with pytest.raises(ExperimentError, match="SQLite"):
        open_study(tmp_path, _settings(), jobs=2)


def test_a_worker_imports_the_command_lines_modules_never_study_jsons(tmp_path):
    (tmp_path / "study.json").write_text(json.dumps(_settings(imports=("evil_mod",)).to_dict()))
    with pytest.raises(ExperimentError, match=r"lists imports \['evil_mod'\], not the --import"):
        work(tmp_path, 1, 2, 0, imports=())


@pytest.mark.parametrize(("name", "jobs"), [("study.db", 1), ("journal.log", 2)])
def test_a_garbage_storage_file_is_named(tmp_path, name, jobs):
    (tmp_path / name).write_bytes(b"garbage, not a study\n")
    with pytest.raises(ExperimentError, match=rf"{name} is not an Optuna storage that can be"):
        open_study(tmp_path, _settings(), jobs=jobs)


@pytest.mark.parametrize(
    ("space", "message"),
    [
        ({"agent.lr": {"type": "float", "low": 0, "high": 1, "log": True}}, "low > 0 with log"),
        ({"agent.lr": {"type": "normal"}}, "type must be float, int or categorical"),
        ({"agent.lr": {"type": "categorical", "choices": []}}, "non-empty list"),
        ({"agent.lr": {"type": "float", "low": 1, "high": 2, "step": 1}}, "unknown fields"),
        ({"agent.nope": {"type": "categorical", "choices": [1]}}, "space agent.nope"),
    ],
)
def test_a_bad_space_is_named(space, message):
    with pytest.raises(ExperimentError, match=message):
        _settings(space=space).validate()


def test_tuning_needs_evaluations_within_the_budget():
    with pytest.raises(ExperimentError, match=r"eval\.every_steps"):
        _settings(steps=200).validate()


def test_the_default_space_covers_the_parts_and_scales_with_the_budget(capsys):
    space = default_space(100_000)
    assert {
        "agent.lr",
        "train.batch_size",
        "agent.target_update_period",
        "returns.n_step",
        "network.hidden_sizes",
        "exploration.eps_steps",
        "train.train_every",
    } <= set(space)
    assert space["exploration.eps_steps"]["low"] == 2000
    assert space["exploration.eps_steps"]["high"] == 50_000
    params = space_from_dict(space)
    _settings(space=space, steps=100_000).validate()  # every key is a config field
    sizes = next(p for p in params if p.key == "network.hidden_sizes")
    assert sizes.decode("[64, 64]") == [64, 64]


def test_the_cli_reports_a_bad_space_file_in_one_line(tmp_path, capsys):
    (tmp_path / "space.json").write_text('{"agent.lr": {"type": "float", "low": 2, "high": 1}}')
    code = main(
        [
            "tune",
            "CartPole-v1",
            "--trials",
            "1",
            "--steps",
            "2000",
            "--space",
            str(tmp_path / "space.json"),
            "--out",
            str(tmp_path / "s"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and "space agent.lr" in err and len(err.splitlines()) == 1


def test_a_trial_number_that_finds_an_older_runs_directory_keeps_it_and_runs(tmp_path):
    # A journal restored from a copy gives out trial numbers whose directories hold runs of
    # trials it no longer knows: the trial must run, and the older files must stay.
    settings = _settings(steps=600, seeds=(0,))
    study_dir = tmp_path / "study"
    older = study_dir / "trials" / "trial-0" / "seed-0"
    older.mkdir(parents=True)
    (older / "config.json").write_text('{"an": "older run"}')
    result = tune(settings, study_dir, 1, progress=False)
    trial = result.study.trials[0]
    assert trial.state.name == "COMPLETE"
    assert trial.user_attrs["replaced_dir"] == "trials/trial-0.replaced-0"
    kept = study_dir / "trials" / "trial-0.replaced-0" / "seed-0" / "config.json"
    assert kept.read_text() == '{"an": "older run"}'
    assert load_config(study_dir / "trials" / "trial-0" / "seed-0").env_id == "CartPole-v1"
