"""``--import`` by meaning: a module given by name, relative path or absolute path is the same
module (matched by name) from any directory; ``eval`` needs only the env's and the network's
modules, not the update rule's."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dqnlib.cli import main

DATA = Path(__file__).parent / "data" / "import_forms"


def dqnlib(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    return subprocess.run([sys.executable, "-m", "dqnlib", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A run trained in ``home`` with ``--import formsenv`` (its env) and ``--import
    ./formsrule.py`` (its update rule); ``away`` is another directory."""
    root = tmp_path_factory.mktemp("forms")
    home, away = root / "home", root / "away"
    shutil.copytree(DATA, home)
    away.mkdir()
    done = dqnlib(
        home, "train", "ImportFormsCorridor-v0", "--import", "formsenv", "--import",
        "./formsrule.py", "--steps", "200", "--run-dir", str(root / "run"), "--no-progress",
        "--set", 'agent.rule={"name": "import_forms_td"}', "--set", "eval.every_steps=0",
        "--set", "train.learning_starts=50", "--set", "checkpoint.every_steps=100",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return home, away, root / "run"


def test_the_run_records_each_module_so_it_imports_from_anywhere(trained):
    home, _, run = trained
    imports = json.loads((run / "config.json").read_text())["imports"]
    assert imports == ["formsenv", str((home / "formsrule.py").resolve())]


def test_eval_from_elsewhere_takes_any_form_of_the_envs_module_and_not_the_rules(
    trained, monkeypatch, capsys
):
    home, away, run = trained
    monkeypatch.chdir(away)
    assert main(["eval", str(run), "--episodes", "2"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert "needs the module formsenv" in lines[0] and "--import formsenv" in lines[0]
    relative = os.path.relpath(home / "formsenv.py", away)
    assert main(["eval", str(run), "--episodes", "2", "--import", relative]) == 0
    assert "ImportFormsCorridor-v0: mean return" in capsys.readouterr().out


def test_resume_from_elsewhere_needs_every_module_in_any_form(trained, monkeypatch, capsys):
    home, away, run = trained
    monkeypatch.chdir(away)
    env_module = str((home / "formsenv.py").resolve())
    resume = ["train", "--resume", str(run), "--steps", "300", "--no-progress"]
    assert main([*resume, "--import", env_module]) == 2
    assert f"--import {(home / 'formsrule.py').resolve()}" in capsys.readouterr().err
    rule_module = os.path.relpath(home / "formsrule.py", away)
    assert main([*resume, "--import", env_module, "--import", rule_module]) == 0
