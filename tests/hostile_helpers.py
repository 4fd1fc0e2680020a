"""Helpers of the hostile-input tests: running dqnlib, hashing trees, poisoning files."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

BASE_STEPS = 400
SEED = 1
TINY = [
    "--set", "eval.every_steps=0", "--set", "early_stop.threshold=null",
    "--set", "checkpoint.every_steps=100", "--set", "network.hidden_sizes=[32]",
    "--set", "train.learning_starts=100", "--no-progress",
]  # fmt: skip
RESUME = ["train", "--resume", "run", "--no-progress"]
WALL_CLOCK = {"wall_time", "train_seconds", "eval_seconds"}
WORKERS = 3
HAS_CUDA = torch.cuda.is_available()


def train_new(*extra: str, steps: int = BASE_STEPS, seed: int | str = SEED) -> list[str]:
    """``train CartPole-v1`` of the tiny kind into ``./run`` (``extra`` comes after, so it
    overrides)."""
    return ["train", "CartPole-v1", "--seed", str(seed), "--steps", str(steps), *TINY,
            "--run-dir", "run", *extra]  # fmt: skip


# --------------------------------------------------------------------------- running dqnlib
@dataclass(repr=False)
class Result:
    argv: list[str]
    rc: int
    stdout: str
    stderr: str

    def __str__(self) -> str:
        return (
            f"$ dqnlib {' '.join(self.argv)}\nexit code {self.rc}\n"
            f"--- stdout\n{self.stdout[-3000:]}\n--- stderr\n{self.stderr[-3000:]}"
        )

    __repr__ = __str__  # pytest shows an assertion's message by its repr


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DQNLIB_DEBUG", "DQNLIB_FAULT")}
    env.update(PYTHONUNBUFFERED="1", MPLBACKEND="Agg", **(extra or {}))
    return env


def dqnlib(cwd: Path, *argv: str, env: dict[str, str] | None = None, script: bool = False,
           timeout: float = 300) -> Result:  # fmt: skip
    """Run ``python -m dqnlib ARGV`` (or the installed ``dqnlib`` script) in ``cwd``."""
    if script:
        found = shutil.which("dqnlib")
        if found is None:
            pytest.skip("the dqnlib script is not installed on PATH")
        head = [found]
    else:
        head = [sys.executable, "-m", "dqnlib"]
    proc = subprocess.run(
        [*head, *argv], cwd=cwd, env=child_env(env), capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip
    return Result(list(argv), proc.returncode, proc.stdout, proc.stderr)


def assert_no_traceback(result: Result) -> None:
    assert "Traceback" not in result.stderr, result
    assert "weights_only=False" not in result.stderr + result.stdout, result


def assert_one_line_error(result: Result, command: str, *mentions: str) -> str:
    """Exit code 2 and a single stderr line ``dqnlib COMMAND: error: ...`` naming ``mentions``."""
    assert result.rc == 2, result
    assert_no_traceback(result)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, f"stderr is {len(lines)} lines, not one\n{result}"
    line = lines[0]
    assert line.startswith(f"dqnlib {command}: error: "), result
    reason = line.removeprefix(f"dqnlib {command}: error: ").strip()
    assert reason and not reason.endswith(":"), f"the error gives no reason\n{result}"
    for text in mentions:
        assert text in line, f"the error does not mention {text!r}\n{result}"
    return line


# --------------------------------------------------------------------------- files
def tree(root: Path) -> tuple[dict[str, str], set[str]]:
    """Every file under ``root`` (symlinks as their targets, not followed) -> its sha256,
    and every directory; paths relative to ``root``."""
    files: dict[str, str] = {}
    dirs: set[str] = set()
    for here, subdirs, names in os.walk(root):
        rel = Path(here).relative_to(root)
        for name in subdirs:
            path = Path(here) / name
            if path.is_symlink():
                files[(rel / name).as_posix()] = "link -> " + os.readlink(path)
            else:
                dirs.add((rel / name).as_posix())
        for name in names:
            path = Path(here) / name
            if path.is_symlink():
                files[(rel / name).as_posix()] = "link -> " + os.readlink(path)
            else:
                files[(rel / name).as_posix()] = hashlib.sha256(path.read_bytes()).hexdigest()
    return files, dirs


def assert_untouched_outside(before: dict[str, str], after: dict[str, str], run: str) -> None:
    """No file outside directory ``run`` was created, changed or deleted."""
    outside = lambda files: {k: v for k, v in files.items() if not k.startswith(run + "/")}  # noqa: E731
    assert outside(after) == outside(before), "files outside the run directory changed"


def resumed_from(result: Result) -> int | None:
    """The step in the ``resuming RUN from its checkpoint at env step N`` line."""
    for line in result.stdout.splitlines():
        if line.startswith("resuming ") and " env step " in line:
            return int(line.rpartition(" env step ")[2].split()[0])
    return None


def changed(before: dict[str, str], after: dict[str, str]) -> list[str]:
    return sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))


def logged_rows(path: Path) -> list[list[str]]:
    """A CSV's header and rows as text, wall-clock columns (wall_time, *_seconds) dropped."""
    rows = list(csv.reader(io.StringIO(path.read_text(), newline="")))
    if not rows:
        return rows
    keep = [i for i, name in enumerate(rows[0])
            if name not in WALL_CLOCK and not name.endswith("_seconds")]  # fmt: skip
    return [[row[i] for i in keep] for row in rows]


def rows_until(rows: list[list[str]], step: int) -> list[list[str]]:
    """The header and the rows logged at env steps up to ``step``."""
    column = rows[0].index("step")
    return [rows[0], *(row for row in rows[1:] if int(row[column]) <= step)]


def assert_rows_kept(before: list[list[str]], path: Path) -> None:
    """Every row logged before is still there, in place and identical (wall clock aside)."""
    now = logged_rows(path)
    assert now[: len(before)] == before, f"{path.name}: earlier rows changed or were lost"


def assert_episodes_once(run: Path) -> list[int]:
    rows = logged_rows(run / "episodes.csv")
    header, body = rows[0], rows[1:]
    assert header.count("episode") == 1 and all(r != header for r in body), "a second header"
    episodes = [int(r[header.index("episode")]) for r in body]
    assert episodes == list(range(len(episodes))), "episode indices lost or duplicated"
    return episodes


def ckpt_steps(run: Path) -> list[int]:
    """Steps of the checkpoints that have a manifest."""
    manifests = (run / "checkpoints").glob("ckpt-*.json")
    return sorted(int(p.stem.removeprefix("ckpt-")) for p in manifests)


def ckpt_path(run: Path, step: int, suffix: str) -> Path:
    return run / "checkpoints" / f"ckpt-{step:012d}{suffix}"


# --------------------------------------------------------------------------- hostile files
class RunsShell:
    """A pickle that would run ``touch MARKER`` when unpickled (plain torch.load does)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch '{self.marker}'",))


MARKER = "UNPICKLED"
IMPORTED = "IMPORTED"
EVIL_MODULE = (
    f"import pathlib\npathlib.Path(__file__).with_name({IMPORTED!r}).write_text('evil_mod ran')\n"
)


def pickle_bytes(obj: object) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def edit_json(path: Path, key: str, value: object) -> object:
    """Set dotted ``key`` in the JSON object at ``path``; returns the old value."""
    data = json.loads(path.read_text())
    node = data
    *parents, last = key.split(".")
    for part in parents:
        node = node[part]
    old = node[last]
    node[last] = value
    path.write_text(json.dumps(data, indent=2))
    return old


def edit_model_meta(path: Path, key: str, value: object) -> None:
    """Change dotted ``key`` of model.pt's metadata, keeping its weights (a weights-only file
    that passes the safe loader)."""
    payload = torch.load(path, weights_only=True)
    meta = json.loads(payload["meta"])
    node = meta
    *parents, last = key.split(".")
    for part in parents:
        node = node[part]
    node[last] = value
    payload["meta"] = json.dumps(meta)
    torch.save(payload, path)


def pickle_all_checkpoints(run: Path, manifest: str) -> None:
    """Replace every checkpoint payload by a pickle that would run a command; ``manifest``:
    "match" (rewritten to the new checksum), "stale" (left as it was) or "none" (deleted)."""
    for step in ckpt_steps(run):
        poison_checkpoint(run, step, manifest)


def poison_checkpoint(run: Path, step: int, manifest: str) -> None:
    payload = ckpt_path(run, step, ".pt")
    data = pickle_bytes({"version": "0.2.0", "state": {"step": step},
                         "agent": RunsShell(run.parent / MARKER)})  # fmt: skip
    payload.write_bytes(data)
    meta = ckpt_path(run, step, ".json")
    if manifest == "match":
        record = json.loads(meta.read_text())
        record.update(bytes=len(data), sha256=hashlib.sha256(data).hexdigest())
        meta.write_text(json.dumps(record))
    elif manifest == "none":
        meta.unlink()


def every_checkpoint(run: Path, change: Callable[[bytes], bytes]) -> None:
    for payload in (run / "checkpoints").glob("ckpt-*.pt"):
        payload.write_bytes(change(payload.read_bytes()))
