"""The hostile-input cases: refusals (one line, exit 2, nothing changed) and allowed
continuations, each a function of a working directory (and the shared base run)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch
from hostile_helpers import (
    EVIL_MODULE,
    HAS_CUDA,
    IMPORTED,
    MARKER,
    RESUME,
    SEED,
    TINY,
    RunsShell,
    assert_one_line_error,
    changed,
    dqnlib,
    edit_json,
    edit_model_meta,
    every_checkpoint,
    pickle_all_checkpoints,
    train_new,
    tree,
)


# --------------------------------------------------------------------------- refusals
@dataclass
class Refusal:
    """A command that must be refused: exit 2, one line naming ``mentions``, nothing changed."""

    argv: list[str]
    setup: Callable[[Path], object] | None = None  # gets the working dir (./run copied first)
    base: bool = False  # copy the trained run to ./run first
    mentions: tuple[str, ...] = ()
    script: bool = False  # through the installed ``dqnlib`` script instead of python -m
    needs_no_cuda: bool = False
    retry: bool = False  # a failed new run: then a good one into the same ./run must work

    @property
    def command(self) -> str:
        return self.argv[0]


def _write(rel: str, text: str | bytes) -> Callable[[Path], None]:
    def setup(cwd: Path) -> None:
        path = cwd / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text if isinstance(text, bytes) else text.encode())

    return setup


def _leftover_csvs(cwd: Path) -> None:
    (cwd / "run" / "config.json").unlink()
    shutil.rmtree(cwd / "run" / "checkpoints")
    (cwd / "run" / "model.pt").unlink()


def _symlinked_log(cwd: Path) -> None:
    outside = cwd / "outside" / "episodes.csv"
    outside.parent.mkdir()
    shutil.move(cwd / "run" / "episodes.csv", outside)
    (cwd / "run" / "episodes.csv").symlink_to(outside)


def _linked(rel: str, dangling: bool = False) -> Callable[[Path], None]:
    """``run/REL`` made a symlink to ``outside/REL`` (its old contents moved there, or a file
    made for it), or to a path that does not exist."""

    def setup(cwd: Path) -> None:
        link, outside = cwd / "run" / rel, cwd / "outside" / rel
        outside.parent.mkdir(parents=True, exist_ok=True)
        link.parent.mkdir(parents=True, exist_ok=True)
        if dangling:
            outside = cwd / "outside" / "missing"
        elif link.exists():
            shutil.move(link, outside)
        else:
            outside.write_text("a file outside the run\n")
        link.symlink_to(outside)

    return setup


def _link_model_to_text(cwd: Path) -> None:
    """run/model.pt a symlink to a text file outside the run (as to /etc/passwd)."""
    (cwd / "passwd").write_text("root:x:0:0:root:/root:/bin/bash\n")
    (cwd / "run" / "model.pt").unlink()
    (cwd / "run" / "model.pt").symlink_to(cwd / "passwd")


def _evil_module(then: Callable[[Path], None]) -> Callable[[Path], None]:
    def setup(cwd: Path) -> None:
        (cwd / "evil_mod.py").write_text(EVIL_MODULE)
        then(cwd)

    return setup


def _config(key: str, value: object) -> Callable[[Path], None]:
    return lambda cwd: edit_json(cwd / "run" / "config.json", key, value)


def _model_meta(key: str, value: object) -> Callable[[Path], None]:
    return lambda cwd: edit_model_meta(cwd / "run" / "model.pt", key, value)


def _model_bytes(change: Callable[[bytes], bytes]) -> Callable[[Path], None]:
    def setup(cwd: Path) -> None:
        path = cwd / "run" / "model.pt"
        path.write_bytes(change(path.read_bytes()))

    return setup


def _model_object(make: Callable[[Path], object]) -> Callable[[Path], None]:
    return lambda cwd: torch.save(make(cwd), cwd / "run" / "model.pt")


EVAL = ["eval", "run", "--episodes", "1"]
EVIL_ID = "evil_mod:CartPole-v1"
PRESET_EVAL_OFF = json.dumps({"eval": {"every_steps": 0},
                              "early_stop": {"threshold": 400, "source": "eval"}})  # fmt: skip

EXP = ('name = "x"\nenv = "CartPole-v1"\nseeds = 1\nsteps = 100\nimports = ["evil_mod"]\n'
       '[[conditions]]\nname = "a"\npreset = "dqn"\n')  # fmt: skip

REFUSALS: dict[str, Refusal] = {
    # -- train: a new run whose settings are wrong
    "unknown env": Refusal(
        ["train", "NoSuchEnv-v0", *TINY, "--run-dir", "run"], mentions=("NoSuchEnv-v0",)),
    "misspelled preset": Refusal(train_new("--preset", "dueling-dqnn"), mentions=("dueling-dqnn",)),
    "--set broken JSON list": Refusal(
        train_new("--set", "network.hidden_sizes=[64,"), mentions=("network.hidden_sizes",)),
    "--set non-number": Refusal(train_new("--set", "agent.lr=fast"), mentions=("agent.lr",)),
    "--set wrong type": Refusal(
        train_new("--set", 'train.batch_size="many"'), mentions=("train.batch_size",)),
    "--set unknown key": Refusal(train_new("--set", "agent.lrr=0.1"), mentions=("lrr",)),
    "agent.lr=Infinity": Refusal(train_new("--set", "agent.lr=Infinity"), mentions=("agent.lr",)),
    "agent.lr=1e999": Refusal(train_new("--set", "agent.lr=1e999"), mentions=("agent.lr",)),
    "agent.gamma=1.5 (0.2's key, out of range)": Refusal(
        train_new("--set", "agent.gamma=1.5"), mentions=("returns.gamma",)),
    "exploration.eps_end=NaN": Refusal(
        train_new("--set", "exploration.eps_end=NaN"), mentions=("exploration.eps_end",)),
    "--seed -1 (then a retry works)": Refusal(train_new(seed=-1), mentions=("seed",), retry=True),
    "--seed 2**32+1": Refusal(train_new(seed=2**32 + 1), mentions=("seed",)),
    "device=cuda without CUDA": Refusal(
        train_new("--set", "device=cuda"), mentions=("cuda",), needs_no_cuda=True),
    "train.batch_size > replay.capacity": Refusal(
        train_new("--set", "replay.capacity=64", "--set", "train.batch_size=128"),
        mentions=("batch_size",)),
    "replay.capacity=10**12, cannot fit in memory (then a retry works)": Refusal(
        train_new("--set", f"replay.capacity={10**12}"), mentions=("replay.capacity",),
        retry=True),
    "preset: eval.every_steps=0, early_stop.source=eval (then a retry works)": Refusal(
        train_new("--preset", "preset.json", "--set", "early_stop.threshold=400"),
        setup=_write("preset.json", PRESET_EVAL_OFF), mentions=("early_stop.source",),
        retry=True),
    "--run-dir is a file": Refusal(
        train_new("--run-dir", "afile"), setup=_write("afile", "not a run\n"), mentions=("afile",)),
    "new run into a dir with leftover CSVs, no config.json": Refusal(
        train_new(), base=True, setup=_leftover_csvs, mentions=("episodes.csv",)),
    "--config holding a JSON list": Refusal(
        ["train", "--config", "old/config.json", "--no-progress", "--run-dir", "run"],
        setup=_write("old/config.json", "[1, 2, 3]\n"), mentions=("config.json",)),
    "train.learning_starts=0 with returns.n_step=3 (issue 39)": Refusal(
        train_new("--set", "returns.n_step=3", "--set", "train.learning_starts=0"),
        mentions=("train.learning_starts", "returns.n_step")),
    "train.learning_starts=4 with train.num_envs=4, returns.n_step=3 (issue 39)": Refusal(
        train_new("--set", "returns.n_step=3", "--set", "train.num_envs=4",
                  "--set", "train.learning_starts=4"),
        mentions=("train.learning_starts", "train.num_envs")),
    "preset file env_id other than the command line's (issue 39)": Refusal(
        train_new("--preset", "p.json"), setup=_write("p.json", '{"env_id": "Acrobot-v1"}'),
        mentions=("Acrobot-v1", "CartPole-v1")),
    "network.hidden_sizes=[200000,200000], over the parameter cap (issue 39)": Refusal(
        train_new("--set", "network.hidden_sizes=[200000,200000]"),
        mentions=("network.hidden_sizes",)),
    "distributed.actors=1000 on a local Ray, over 4 per core (issue 39)": Refusal(
        train_new("--set", "distributed.actors=1000", "--set", 'distributed.backend="ray"'),
        mentions=("distributed.actors", "distributed.address"), retry=True),
    "--config with --set imports=[...], recording an import not made (issue 39)": Refusal(
        ["train", "--config", "run/config.json", "--set", 'imports=["json"]', "--no-progress",
         "--run-dir", "again"], base=True, mentions=("imports", "--import")),
    "new run, run/config.json a dangling symlink (issue 39)": Refusal(
        train_new(), setup=_linked("config.json", dangling=True), mentions=("config.json",)),
    # -- train --resume: a run directory that is not what it claims
    **{f"--resume with {rel} a symlink out of the run (issue 39)": Refusal(
        [*RESUME, "--steps", "600"], base=True, setup=_linked(rel), mentions=(rel,))
       for rel in ("episodes.png", "summary.json", "model.pt", "model_best.pt", "checkpoints",
                   "config.json", "updates.csv", "events.csv", "eval.csv", "throughput.csv")},
    "--resume --steps below the checkpoint's step (issue 39)": Refusal(
        [*RESUME, "--steps", "200"], base=True, mentions=("train.total_steps", "400")),
    "--resume, config.json train.total_steps below the checkpoint's (issue 39)": Refusal(
        RESUME, base=True, setup=_config("train.total_steps", 200),
        mentions=("train.total_steps", "400")),
    "--resume config.json a JSON list": Refusal(
        RESUME, base=True, setup=_write("run/config.json", "[]\n"), mentions=("config.json",)),
    "--resume after returns.n_step 3 -> 7": Refusal(
        [*RESUME, "--steps", "600"], base=True, setup=_config("returns.n_step", 7),
        mentions=("returns.n_step", "3", "7")),
    "--resume after replay.capacity 50000 -> 12345": Refusal(
        [*RESUME, "--steps", "600"], base=True, setup=_config("replay.capacity", 12345),
        mentions=("replay.capacity", "50000", "12345")),
    "--resume after train.num_envs 1 -> 2": Refusal(
        [*RESUME, "--steps", "600"], base=True, setup=_config("train.num_envs", 2),
        mentions=("train.num_envs", "1", "2")),
    "--resume, every checkpoint a pickle, manifest matching": Refusal(
        [*RESUME, "--steps", "600"], base=True,
        setup=lambda cwd: pickle_all_checkpoints(cwd / "run", "match")),
    "--resume, every checkpoint a pickle, manifest stale": Refusal(
        [*RESUME, "--steps", "600"], base=True,
        setup=lambda cwd: pickle_all_checkpoints(cwd / "run", "stale")),
    "--resume, every checkpoint a pickle, no manifest": Refusal(
        [*RESUME, "--steps", "600"], base=True,
        setup=lambda cwd: pickle_all_checkpoints(cwd / "run", "none")),
    "--resume, every checkpoint truncated": Refusal(
        [*RESUME, "--steps", "600"], base=True,
        setup=lambda cwd: every_checkpoint(cwd / "run", lambda data: data[: len(data) // 2])),
    "--resume with episodes.csv a symlink out of the run": Refusal(
        [*RESUME, "--steps", "600"], base=True, setup=_symlinked_log, mentions=("episodes.csv",)),
    "--resume, config.json env id imports a module (python -m)": Refusal(
        [*RESUME, "--steps", "600"], base=True,
        setup=_evil_module(_config("env_id", EVIL_ID)), mentions=("evil_mod",)),
    "--resume, config.json env id imports a module (dqnlib script)": Refusal(
        [*RESUME, "--steps", "600"], base=True, script=True,
        setup=_evil_module(_config("env_id", EVIL_ID)), mentions=("evil_mod",)),
    # -- eval
    "eval --episodes 0": Refusal(["eval", "run", "--episodes", "0"], base=True,
                                 mentions=("--episodes",)),
    "eval of a zero-byte model.pt": Refusal(
        EVAL, base=True, setup=_model_bytes(lambda data: b""), mentions=("model.pt",)),
    "eval of model.pt a link to a text file (issue 39)": Refusal(
        EVAL, base=True, setup=_link_model_to_text, mentions=("model.pt", "not a dqnlib model")),
    "eval of a truncated model.pt": Refusal(
        EVAL, base=True, setup=_model_bytes(lambda data: data[: len(data) // 2]),
        mentions=("model.pt",)),
    "eval of a model.pt pickle running a command": Refusal(
        EVAL, base=True, setup=_model_object(
            lambda cwd: {"state_dict": RunsShell(cwd / MARKER), "meta": "{}"}),
        mentions=("model.pt",)),
    "eval of a model.pt holding a whole nn.Module (torch.save(model))": Refusal(
        EVAL, base=True, setup=_model_object(lambda cwd: torch.nn.Linear(4, 2)),
        mentions=("model.pt",)),
    "eval, model.pt env id imports a module (python -m)": Refusal(
        EVAL, base=True, setup=_evil_module(_model_meta("config.env_id", EVIL_ID)),
        mentions=("evil_mod",)),
    "eval, model.pt env id imports a module (dqnlib script)": Refusal(
        EVAL, base=True, script=True, setup=_evil_module(_model_meta("config.env_id", EVIL_ID)),
        mentions=("evil_mod",)),
    "eval, model.pt metadata hidden_sizes=[60000, 60000]": Refusal(
        EVAL, base=True, setup=_model_meta("config.network.hidden_sizes", [60000, 60000]),
        mentions=("model.pt",)),
    # -- experiment
    "experiment file listing imports, no --import (issue 39)": Refusal(
        ["experiment", "exp.toml", "--out", "out"], setup=_evil_module(_write("exp.toml", EXP)),
        mentions=("--import evil_mod",)),
    # -- presets
    "presets of an unknown env id (issue 39)": Refusal(["presets", "NoSuch-v0"],
                                                       mentions=("NoSuch-v0",)),
    # -- plot
    "plot --window 0": Refusal(["plot", "run", "--window", "0"], base=True,
                               mentions=("--window",)),
    "plot of a zero-byte episodes.csv": Refusal(
        ["plot", "run", "-o", "out.png"], base=True, setup=_write("run/episodes.csv", b""),
        mentions=("episodes.csv",)),
}  # fmt: skip


def _refusal(cwd: Path, case: Refusal, base: Path | None) -> None:
    if case.needs_no_cuda and HAS_CUDA:
        pytest.skip("CUDA is available here")
    cwd.mkdir(parents=True)
    if base is not None:
        shutil.copytree(base, cwd / "run")
    if case.setup is not None:
        case.setup(cwd)
    before, dirs_before = tree(cwd)
    result = dqnlib(cwd, *case.argv, script=case.script)
    after, dirs_after = tree(cwd)
    assert not (cwd / MARKER).exists(), f"a pickle in a run file was executed\n{result}"
    assert not (cwd / IMPORTED).exists(), f"a module named in a run file was imported\n{result}"
    assert_one_line_error(result, case.command, *case.mentions)
    assert changed(before, after) == [], f"files changed by a refused command\n{result}"
    new_dirs = dirs_after - dirs_before
    assert new_dirs <= {"run"}, f"directories created: {sorted(new_dirs)}\n{result}"
    if case.retry:  # nothing of the failed start (an orphan config.json) blocks a retry
        retry = dqnlib(cwd, *train_new(steps=100))
        assert retry.rc == 0, f"the retry after a failed start was refused\n{retry}"
        assert json.loads((cwd / "run" / "config.json").read_text())["seed"] == SEED
