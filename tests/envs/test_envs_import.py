"""dqnlib.envs without MuJoCo: lazy imports and the install hint (runs with or without MuJoCo)."""

import os
import subprocess
import sys

import gymnasium as gym
import pytest

from dqnlib.envs import PICK_ID, PICK_IMAGE_ID, register_envs


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        timeout=120,
    )


def test_register_envs_is_idempotent_and_lists_both_ids():
    register_envs()
    register_envs()
    assert PICK_ID in gym.registry
    assert PICK_IMAGE_ID in gym.registry
    assert gym.registry[PICK_IMAGE_ID].kwargs == {"observation": "image"}


def test_importing_and_registering_does_not_import_mujoco():
    result = _run("import sys, dqnlib.envs as e; e.register_envs(); print('mujoco' in sys.modules)")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_making_the_env_without_mujoco_says_how_to_install():
    result = _run(
        "import sys; sys.modules['mujoco'] = None\n"
        "import gymnasium as gym, dqnlib.envs as e; e.register_envs()\n"
        "try:\n"
        "    gym.make('dqnlib/Pick-v1')\n"
        "except ModuleNotFoundError as err:\n"
        "    print('caught', err)\n"
    )
    assert result.returncode == 0, result.stderr
    assert "caught" in result.stdout
    assert "pip install dqnlib[mujoco]" in result.stdout


def test_scripted_example_runs_and_saves_a_gif(tmp_path):
    pytest.importorskip("dqnlib.envs.pick")
    gif = tmp_path / "pick.gif"
    result = subprocess.run(
        [sys.executable, "examples/pick_scripted.py", "--episodes", "1", "--gif", str(gif)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    if result.returncode != 0 and "MUJOCO_GL" in result.stderr:
        pytest.skip("no working GL backend for offscreen rendering")
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("success 1/1") == 3
    assert gif.stat().st_size > 10_000
