"""The command line: train, eval, plot end to end; user errors are one line with exit code 2."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from dqnlib.cli import build_parser, main


def run_cli(*args, check=True):
    result = subprocess.run(
        [sys.executable, "-m", "dqnlib", *args], capture_output=True, text=True, timeout=300
    )
    if check:
        assert result.returncode == 0, result.stderr
    return result


def test_train_eval_plot_end_to_end(tmp_path):
    run_dir = tmp_path / "run"
    out = run_cli(
        "train", "CartPole-v1", "--preset", "ddqn-failure", "--seed", "1", "--steps", "1500",
        "--set", "network.hidden_sizes=[32]", "--set", "eval.every_steps=500",
        "--set", "eval.episodes=2", "--run-dir", str(run_dir), "--no-progress",
    ).stdout  # fmt: skip
    for name in (
        "episodes.csv",
        "updates.csv",
        "eval.csv",
        "config.json",
        "model.pt",
        "episodes.png",
    ):
        assert (run_dir / name).is_file(), name
        assert str(run_dir / name) in out
    config = json.loads((run_dir / "config.json").read_text())
    assert config["seed"] == 1 and config["network"]["hidden_sizes"] == [32]
    assert config["replay"]["partitions"][0]["name"] == "failure"
    episodes = pd.read_csv(run_dir / "episodes.csv")
    assert "fill_failure" in episodes.columns
    assert len(pd.read_csv(run_dir / "eval.csv")) == 3

    evaluated = run_cli("eval", str(run_dir), "--episodes", "3").stdout
    assert "mean return" in evaluated and "over 3 greedy episodes" in evaluated

    figure = tmp_path / "fig.png"
    run_cli("plot", str(run_dir), str(run_dir), "-o", str(figure))
    assert figure.stat().st_size > 1000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["train", "NoSuchEnv-v0", "--steps", "10"], "cannot make environment 'NoSuchEnv-v0'"),
        (["train", "CartPole-v1", "--preset", "turbo"], "unknown preset 'turbo'"),
        (["train", "CartPole-v1", "--set", "agent.lrr=1"], "unknown config key agent.lrr"),
        (["train", "CartPole-v1", "--set", "agent.lr=fast"], "agent.lr must be a number"),
        (["train", "Pendulum-v1", "--steps", "10"], "action space Box"),
        (["eval", "/nonexistent/run"], "run directory /nonexistent/run does not exist"),
        (["plot", "/nonexistent/run"], "run directory /nonexistent/run does not exist"),
    ],
)
def test_user_errors_are_one_line_exit_2(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_help_describes_every_command():
    parser = build_parser()
    text = parser.format_help()
    for command in ("train", "eval", "plot", "presets"):
        assert command in text
    result = run_cli("train", "--help")
    for flag in ("--preset", "--seed", "--steps", "--set", "--run-dir"):
        assert flag in result.stdout


def test_an_image_env_without_its_extra_names_the_extra(capsys):
    try:
        import ale_py  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("ale-py is installed here")
    assert main(["train", "ALE/BeamRider-v5", "--steps", "10"]) == 2
    assert "install the 'atari' extra" in capsys.readouterr().err
