"""Experiments: experiment files, the resumable parallel runner and ``dqnlib compare``."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dqnlib.cli import main
from dqnlib.config import Config
from dqnlib.experiments import ExperimentError, load_spec, spec_from_dict
from dqnlib.experiments.compare import compare
from dqnlib.experiments.runner import prepare, run_dir_of

TINY = [
    "network.hidden_sizes=[32]",
    "train.learning_starts=100",
    "eval.every_steps=500",
    "eval.episodes=2",
    "checkpoint.every_steps=250",
    "early_stop.threshold=null",
]


def _write_toml(path: Path, steps: int, seeds: int = 2) -> Path:
    overrides = ", ".join(json.dumps(o) for o in TINY)
    path.write_text(
        f'name = "tiny"\nenv = "CartPole-v1"\nseeds = {seeds}\nsteps = {steps}\n'
        f"set = [{overrides}]\n\n"
        '[[conditions]]\nname = "dqn"\npreset = "dqn"\n\n'
        '[[conditions]]\nname = "ddqn"\npreset = "ddqn"\nset = ["network.dueling=true"]\n'
    )
    return path


def test_an_experiment_file_names_every_run(tmp_path):
    spec = load_spec(_write_toml(tmp_path / "e.toml", 900, seeds=3))
    runs = spec.runs()
    assert [(r.condition.name, r.seed) for r in runs[:3]] == [("dqn", 0), ("ddqn", 0), ("dqn", 1)]
    assert len(runs) == 6 and runs[1].key == "CartPole-v1/ddqn/seed-0"
    config = runs[1].config()
    assert config.network.dueling and config.network.hidden_sizes == (32,)
    assert config.train.total_steps == 900 and config.seed == 0
    # the same spec through JSON, and the CLI arguments that train one run
    assert spec_from_dict(spec.to_dict()) == spec
    assert runs[1].train_args()[:2] == ["CartPole-v1", "--seed"]


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"name": "x", "env": "CartPole-v1", "sed": 3}, "unknown keys ['sed']"),
        ({"name": "x", "env": "CartPole-v1", "envs": ["CartPole-v1"]}, "one of env"),
        ({"name": "a/b", "env": "CartPole-v1"}, "name must be"),
        ({"name": "x", "env": "CartPole-v1", "seeds": [1, 1]}, "distinct ints"),
        ({"name": "x", "env": "CartPole-v1", "seeds": 0}, "seeds must be >= 1"),
        ({"name": "x", "env": "CartPole-v1", "steps": 0}, "steps must be an int >= 1"),
        (
            {"name": "x", "env": "CartPole-v1", "conditions": [{"name": "a"}, {"name": "a"}]},
            "distinct",
        ),
        (
            {"name": "x", "env": "CartPole-v1", "conditions": [{"name": "a", "preset": "p.json"}]},
            "no preset file",
        ),
    ],
)
def test_a_bad_experiment_file_is_named_in_one_line(data, message):
    with pytest.raises(ExperimentError, match=message.replace("[", r"\[").replace("]", r"\]")):
        spec_from_dict(data)


def test_a_bad_override_fails_before_any_run_with_its_condition_named(tmp_path, capsys):
    spec = {
        "name": "x",
        "env": "CartPole-v1",
        "conditions": [{"name": "fine"}, {"name": "broken", "set": ["agent.lr=-1"]}],
    }
    (tmp_path / "x.json").write_text(json.dumps(spec))
    assert main(["experiment", str(tmp_path / "x.json"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "condition 'broken'" in err and "agent.lr" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out" / "runs").exists()


def test_an_unknown_env_fails_before_any_directory_is_made(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["seeds", "Nope-v0", "--seeds", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot make environment 'Nope-v0'" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_preset_file_is_found_beside_the_experiment_file(tmp_path):
    (tmp_path / "mine.json").write_text(json.dumps({"agent": {"lr": 0.00123}}))
    data = {"name": "x", "env": "CartPole-v1", "conditions": [{"name": "m", "preset": "mine.json"}]}
    (tmp_path / "x.json").write_text(json.dumps(data))
    spec = load_spec(tmp_path / "x.json")
    assert spec.conditions[0].preset == str((tmp_path / "mine.json").resolve())
    assert spec.runs()[0].config().agent.lr == 0.00123


def test_an_experiment_directory_grows_but_never_changes_a_run(tmp_path):
    spec = load_spec(_write_toml(tmp_path / "e.toml", 900))
    prepare(spec, tmp_path / "exp")
    more = spec_from_dict({**spec.to_dict(), "seeds": [0, 1, 2]})
    assert prepare(more, tmp_path / "exp").seeds == (0, 1, 2)
    changed = spec.to_dict()
    changed["conditions"][0]["set"] = ["agent.lr=0.01"]
    with pytest.raises(ExperimentError, match="condition 'dqn' is defined differently"):
        prepare(spec_from_dict(changed), tmp_path / "exp")
    with pytest.raises(ExperimentError, match="steps"):
        prepare(spec_from_dict({**spec.to_dict(), "steps": 901}), tmp_path / "exp")


def _wait_for(condition, timeout: float, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert process.poll() is None, process.communicate()[0]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


def _runs_of(parent: int) -> dict[int, Path]:
    """The training processes an experiment process started: pid -> run directory (Linux)."""
    runs = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            argv = (stat.parent / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError, IndexError):
            continue  # gone meanwhile
        if ppid == parent and b"--run-dir" in argv:
            runs[int(stat.parent.name)] = Path(argv[argv.index(b"--run-dir") + 1].decode())
    return runs


def _status(pid: int) -> dict[str, str]:
    """/proc/PID/status as a dict; {} once the process is gone."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return {}
    return dict(line.split(":\t", 1) for line in lines if ":\t" in line)


def _state(pid: int) -> str:
    """T: stopped, Z: a zombie, "": gone (R, S, D: running)."""
    return _status(pid).get("State", "")[:1]


def _term_pending_or_gone(pid: int) -> bool:
    status = _status(pid)
    if status.get("State", "Z")[0] == "Z":
        return True
    pending = int(status["ShdPnd"], 16) | int(status["SigPnd"], 16)
    return bool(pending >> (signal.SIGTERM - 1) & 1)


def _signal(pids, signum: int) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signum)


@pytest.mark.long
@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads /proc (Linux)")
def test_two_jobs_run_an_experiment_that_is_interrupted_and_resumed(tmp_path):
    """2 conditions x 2 seeds with --jobs 2; Ctrl-C once a run finished and a later one has
    a checkpoint; the same command then trains only what is left, resuming from checkpoints,
    and compare reads the whole experiment.

    No race with the clock: the running trainings are stopped (SIGSTOP) where a run has
    finished and a running one has a checkpoint, then the experiment gets the Ctrl-C, and
    the trainings go on only once its SIGTERM is pending, so none can finish meanwhile."""
    file = _write_toml(tmp_path / "e.toml", 1000)
    exp = tmp_path / "exp"
    command = [
        sys.executable,
        "-m",
        "dqnlib",
        "experiment",
        str(file),
        "--jobs",
        "2",
        "--out",
        str(exp),
    ]
    spec = load_spec(file)
    dirs = [run_dir_of(exp, run) for run in spec.runs()]
    # Ctrl-C as in a terminal: a test process started in the background may ignore SIGINT,
    # which its children inherit (the experiment then trained to the end and exited 0).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        first = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
    finally:
        signal.signal(signal.SIGINT, previous)

    def unfinished_with_a_checkpoint(run_dirs) -> bool:
        return any(
            list((d / "checkpoints").glob("*.pt")) and not (d / "done.json").is_file()
            for d in run_dirs
        )

    _wait_for(lambda: any((d / "done.json").is_file() for d in dirs), 120, first)
    while True:
        _wait_for(lambda: unfinished_with_a_checkpoint(dirs), 120, first)
        running = _runs_of(first.pid)
        _signal(running, signal.SIGSTOP)
        _wait_for(lambda: all(_state(p) in "TZ" for p in running), 60, first)  # noqa: B023
        frozen = {pid: d for pid, d in running.items() if _state(pid) == "T"}
        if unfinished_with_a_checkpoint(frozen.values()):
            break
        _signal(running, signal.SIGCONT)  # that one had just ended: wait for the next
        time.sleep(0.1)
    first.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 60
    while not all(_term_pending_or_gone(pid) for pid in running):
        assert time.monotonic() < deadline, "the experiment did not stop its runs"
        time.sleep(0.05)
    _signal(running, signal.SIGCONT)  # the pending SIGTERM ends each before it runs on
    out, _ = first.communicate(timeout=60)
    assert first.returncode == 130, out
    assert "interrupted: the same command carries on" in out
    finished = {d: (d / "done.json").read_bytes() for d in dirs if (d / "done.json").is_file()}
    broken = [d for d in dirs if d not in finished and list((d / "checkpoints").glob("*.pt"))]
    assert finished and broken and len(finished) < 4
    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stdout + second.stderr
    assert f"{len(finished)} finished earlier" in second.stdout
    for d in broken:
        assert f"start {d.relative_to(exp / 'runs')} (resuming)" in second.stdout
    for d, done in finished.items():  # not trained again
        assert (d / "done.json").read_bytes() == done
    for d in dirs:
        episodes = pd.read_csv(d / "episodes.csv")
        assert episodes["episode"].tolist() == list(range(len(episodes)))  # no row twice
        assert episodes["step"].iloc[-1] <= 1000 and (d / "model.pt").is_file()
    result = compare([exp])
    assert result.table["condition"].tolist() == ["dqn", "ddqn"]
    assert (result.table["runs"] == 2).all() and not result.left_out
    assert all(p.is_file() for p in result.files)


def _fake_run(
    exp: Path,
    run,
    returns_at: list[tuple[int, float]],
    episodes: list[tuple[int, float]],
    budget: int,
) -> None:
    run_dir = run_dir_of(exp, run)
    run_dir.mkdir(parents=True)
    config = Config()
    config.train.total_steps = budget
    (run_dir / "config.json").write_text(config.to_json())
    pd.DataFrame(
        {
            "episode": range(len(episodes)),
            "step": [s for s, _ in episodes],
            "episode_return": [r for _, r in episodes],
        }
    ).to_csv(run_dir / "episodes.csv", index=False)
    pd.DataFrame(
        {"step": [s for s, _ in returns_at], "mean_return": [r for _, r in returns_at]}
    ).to_csv(run_dir / "eval.csv", index=False)
    (run_dir / "done.json").write_text("{}")


def test_compare_computes_the_table_and_the_grid_by_hand(tmp_path):
    """Four seeds with final returns 100, 200, 300, 400: IQM = mean of the middle two = 250;
    steps to 250: 200, 200, censored at the budget 400 (twice) -> IQM (200 + 400) / 2 = 300."""
    spec = spec_from_dict({"name": "h", "env": "CartPole-v1", "seeds": 4, "steps": 400})
    exp = tmp_path / "exp"
    prepare(spec, exp)
    finals = [300.0, 100.0, 400.0, 200.0]
    for run, final in zip(spec.runs(), finals, strict=True):
        early = 300.0 if final >= 300 else 0.0
        _fake_run(
            exp,
            run,
            [(100, 0.0), (200, early), (400, final)],
            [(50, 10.0), (150, 20.0), (400, 30.0)],
            budget=400,
        )
    result = compare([exp], threshold=250, points=4, window=1, reps=500)
    row = result.table.iloc[0]
    assert row["final return iqm"] == 250.0 and row["final return mean"] == 250.0
    assert row["steps to threshold iqm"] == 300.0 and row["reached threshold"] == "2/4"
    # area of the seed ending at 400 with early 300: (0+300)/2*100 + (300+400)/2*200 = 85000 / 300
    assert row["area iqm"] == pytest.approx(
        np.mean(
            sorted(
                [
                    ((0 + e) / 2 * 100 + (e + f) / 2 * 200) / 300
                    for f, e in [(300, 300), (100, 0), (400, 300), (200, 0)]
                ]
            )[1:3]
        )
    )
    evals = result.curves[result.curves["curve"] == "eval"]
    assert evals["x"].tolist() == [0, 100, 200, 300, 400]
    assert np.isnan(evals["centre"].iloc[0]) and evals["runs"].tolist() == [0, 4, 4, 4, 4]
    # at step 300 each seed is halfway between its 200 and 400 values; the median of those
    halfway = sorted((e + f) / 2 for f, e in [(300, 300), (100, 0), (400, 300), (200, 0)])
    assert evals["centre"].iloc[3] == pytest.approx(np.median(halfway))
    assert (tmp_path / "exp" / "compare_table.csv").is_file()


def test_compare_refuses_a_directory_that_is_no_experiment(tmp_path, capsys):
    assert main(["compare", str(tmp_path)]) == 2
    assert "is not an experiment directory" in capsys.readouterr().err


@pytest.mark.long  # a minute: experiment, compare and tune processes
def test_a_users_env_and_part_are_run_compared_and_tuned_by_name(tmp_path):
    """An experiment file naming the user's module (imported because ``--import`` gives it
    too): its env and sampler by name in every run process, then compare; and a tuning study
    on the same parts."""
    from tests.test_cli_import import USER_MODULE

    (tmp_path / "chainmod.py").write_text(USER_MODULE)
    spec = {
        "name": "chain",
        "env": "Chain-v0",
        "seeds": 2,
        "steps": 300,
        "imports": ["chainmod"],
        "set": [
            "train.learning_starts=50",
            "eval.every_steps=100",
            "eval.episodes=2",
            "network.hidden_sizes=[16]",
        ],
        "conditions": [{"name": "uniform"}, {"name": "recent", "set": ['replay.sampler="recent"']}],
    }
    (tmp_path / "chain.json").write_text(json.dumps(spec))

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "dqnlib", *args],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=300,
        )

    ran = cli("experiment", "chain.json", "--jobs", "2", "--import", "chainmod")
    assert ran.returncode == 0, ran.stdout + ran.stderr
    record = json.loads(
        (tmp_path / "experiments/chain/runs/Chain-v0/recent/seed-1/config.json").read_text()
    )
    assert record["replay"]["sampler"]["name"] == "recent" and record["imports"] == ["chainmod"]
    compared = cli("compare", "experiments/chain")
    assert compared.returncode == 0, compared.stderr
    table = pd.read_csv(tmp_path / "experiments/chain/compare_table.csv")
    assert table["condition"].tolist() == ["uniform", "recent"] and (table["runs"] == 2).all()
    pytest.importorskip("optuna")
    space = {"replay.sampler.args.window": {"type": "int", "low": 20, "high": 80}}
    (tmp_path / "space.json").write_text(json.dumps(space))
    tuned = cli(
        "tune",
        "Chain-v0",
        "--import",
        "chainmod",
        "--trials",
        "2",
        "--steps",
        "300",
        "--space",
        "space.json",
        "--set",
        'replay.sampler="recent"',
        "--set",
        "eval.every_steps=100",
        "--set",
        "train.learning_starts=50",
        "--no-progress",
    )
    assert tuned.returncode == 0, tuned.stdout + tuned.stderr
    preset = json.loads((tmp_path / "studies/Chain-v0-300/best_preset.json").read_text())
    assert preset["replay"]["sampler"]["name"] == "recent"
    assert 20 <= preset["replay"]["sampler"]["args"]["window"] <= 80


def test_a_ctrl_c_that_lands_where_python_swallows_it_still_stops_the_experiment(
    tmp_path, monkeypatch
):
    """A SIGINT raised inside an at-fork hook (a run's process starting) is "ignored" by
    Python; the experiment trained on to the end and exited 0. The interrupt is now recorded
    by a handler and raised by the loop."""
    import dqnlib.experiments.runner as runner

    real_launch = runner._launch
    launched = []

    def launch_and_interrupt(*args, **kwargs):
        job = real_launch(*args, **kwargs)
        launched.append(job)
        if len(launched) == 1:
            try:  # as an at-fork hook does: the exception of the signal never leaves
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
            except KeyboardInterrupt:
                pass
        return job

    monkeypatch.setattr(runner, "_launch", launch_and_interrupt)
    spec = load_spec(_write_toml(tmp_path / "e.toml", 1500))
    # as in a terminal, whatever the test process was started with (nohup ignores SIGINT)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            runner.run_experiment(spec, tmp_path / "exp", jobs=1, echo=lambda line: None)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(launched) == 1  # stopped at once: no later run was started
    assert launched[0].process.poll() is not None  # and the running one was stopped


def test_an_experiment_started_with_sigint_ignored_leaves_it_ignored(tmp_path):
    # A process started in the background or under nohup ignores Ctrl-C on purpose; the
    # runner's Ctrl-C handler must not turn that back on.
    import dqnlib.experiments.runner as runner

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with runner._deferred_interrupt() as interrupted:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert not interrupted.is_set()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_curve_goes_on_dashed_over_the_runs_left_when_one_stops_early():
    # A run the divergence guard stopped at step 30,000 used to end its condition's curve
    # there (drawn only where every run has a value), hiding the four runs that went on.
    from dqnlib.experiments.compare_figures import segments

    runs = [5, 5, 5, 4, 4, 4, 0]
    line = pd.DataFrame({"x": range(7), "centre": 0.0, "low": 0.0, "high": 0.0, "runs": runs})
    every, fewer = segments(line)
    assert list(every["x"]) == [0, 1, 2]
    assert list(fewer["x"]) == [2, 3, 4, 5]  # from the last full point, to the last run's end
    whole, none = segments(line.assign(runs=5))
    assert len(whole) == 7 and none.empty
