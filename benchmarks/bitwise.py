"""Bit for bit: does a tree's dqnlib train exactly as an old commit's does?

    python -m benchmarks.bitwise [--commit fd094d2] [--steps 2000] [--only NAME ...]
                                 [--tree DIR] [--jobs 2] [--out DIR] [--keep DIR]

Each of `RUNS` trains twice through the CLI, with the dqnlib of ``--tree`` (the repo root;
copied at the start, so edits made meanwhile do not count) and with the commit's (``git
archive``), each child outside the repo with ``PYTHONPATH`` set to its copy (checked). The
parent imports no dqnlib: it compares model.pt and the final checkpoint (networks, optimizer,
replay, random states), read with ``torch.load(weights_only=True)``, tensor by tensor bit for
bit, the plain values but clock times, and episodes.csv and updates.csv cell for cell.
A checkpoint of the 0.2.0 layout is read in 0.3.0's (``layout_0_3``: the same values under the
keys 0.3.0 gives them, the replays' unused n-step windows left out), and a config key 0.3.0
moved (``MOVED``) at its new place; a log column listed in ``EXPECTED`` is left out, with its
reason in the results. Writes benchmarks/results/bitwise-COMMIT.md and .csv; exit code 0 only
if all are identical.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from fnmatch import fnmatchcase
from io import BytesIO
from pathlib import Path
from typing import Any

import torch

# name -> (preset, extra --set KEY=VALUE overrides); every run also gets COMMON.
RUNS: dict[str, tuple[str, tuple[str, ...]]] = {
    "dueling-ddqn": ("dueling-ddqn", ()),
    "ddqn-per-2envs": ("ddqn", ("replay.sampler=prioritized", "train.num_envs=2")),
    "rainbow": ("rainbow", ()),
    "iqn": ("iqn", ()),
    "pqn": ("pqn", ()),
    # The thesis' partitioned memory: terminal transitions in a 'failure' partition (8 of 64).
    "partitioned": ("dueling-ddqn-failure", ()),
    "distributed-sync": ("dueling-ddqn", ("distributed.actors=2", "distributed.backend=sync")),
}
COMMON = ("eval.every_steps=0", "early_stop.threshold=null", "torch_threads=1")
ENV_ID, SEED, DEFAULT_COMMIT = "CartPole-v1", 0, "fd094d2"
REPO = Path(__file__).resolve().parents[1]
LOGS = ("episodes.csv", "updates.csv")  # compared cell for cell
# Leaves the tree's files hold and the commit's do not (a path inside the leaf's, ``*`` for any
# part such as a partition's index -> why): not differences.
ADDED: dict[str, str] = {
    "/meta/needs_imports": "0.3's model.pt records the --import modules greedy play needs",
    "/config/eval/keep_best": "0.3's eval.keep_best (model_best.pt), inert with evaluation off",
    "/callbacks/0/good": "0.3's divergence guard checkpoints its healthy snapshot (a copy of "
    "networks and optimizer from its last healthy check), for resume and rollback",
    "/checks": "0.3's collector checkpoints its absurd-observation report counters",
    "/hidden": "0.3's actor checkpoints its recurrent states (None without a recurrent network)",
    "/config/network/recurrent": "0.3's recurrent core (null: none)",
    "/config/network/recurrent_size": "0.3's recurrent core's width (unused without one)",
    "/config/sequence": "0.3's sequence replay settings (unused without a recurrent network)",
    "/config/offline": "0.3's offline section (dataset null: an online run)",
    "/config/replay/partitions/*/dataset": "0.3's dataset partitions for offline-to-online "
    "(null: a partition filled online)",
}
# Config keys 0.3 moved under the part that reads them (0.2.0's path -> 0.3's, under config/):
# the same value at its new place is no difference.
MOVED = {"agent/gamma": "returns/gamma", "replay/n_step": "returns/n_step",
         "replay/batch_size": "train/batch_size"}  # fmt: skip
# (run, log) -> (a column that differs by design, why): left out of that comparison.
EXPECTED: dict[tuple[str, str], tuple[str, str]] = {
    ("distributed-sync", "updates.csv"): (
        "update",
        "0.3 numbers a logged update as the learner counted it; 0.2's distributed trainer "
        "wrote the count at the end of the round",
    ),
}
VOLATILE = ("seconds", "wall_time", "written")  # leaf keys / CSV columns holding clock time
CHILD_ENV = {"PYTHONHASHSEED": "0", "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1",
             "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}  # fmt: skip
COLUMNS = {  # result column -> markdown header
    "run": "run", "args": "command args", "model_tensors": "model tensors",
    "checkpoint_tensors": "checkpoint tensors", "plain_values": "plain values",
    "episodes": "episodes", "episodes_identical": "episodes.csv identical",
    "identical": "identical", "max_abs_diff": "max abs diff (model)",
    "checkpoint_max_abs_diff": "max abs diff (checkpoint)",
    "first_difference": "first difference", "seconds": "s (tree / commit)",
}  # fmt: skip
# The child: import dqnlib, check where from, then run its CLI as `python -m dqnlib` does.
BOOT = """import runpy, sys; from pathlib import Path; import dqnlib
root, found = Path(sys.argv[1]).resolve(), Path(dqnlib.__file__).resolve()
print(found, flush=True)
if root not in found.parents: sys.exit(f"dqnlib imported from {found}, not from {root}")
sys.argv = ["dqnlib", *sys.argv[2:]]
runpy.run_module("dqnlib", run_name="__main__", alter_sys=True)"""


@dataclass
class Diff:
    """The outcome of comparing two payloads leaf by leaf."""

    tensors: int = 0
    plain: int = 0
    differing: tuple[str, ...] = ()
    max_diff: float = 0.0


def run_args(name: str, steps: int, run_dir: Path) -> list[str]:
    """The ``dqnlib`` CLI arguments of run `name`."""
    preset, extra = RUNS[name]
    args = ["train", ENV_ID, "--preset", preset, "--seed", str(SEED), "--steps", str(steps)]
    args += ["--run-dir", str(run_dir), "--no-progress"]
    return args + [word for item in (*COMMON, *extra) for word in ("--set", item)]


def git(repo: Path, *args: str) -> bytes:
    """Output of ``git -C repo ARGS``; `RuntimeError` with git's message when it fails."""
    done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"git {' '.join(args)}: {done.stderr.decode(errors='replace')}")
    return done.stdout


def export_tree(sha: str, dest: Path) -> Path:
    """Write the commit's ``dqnlib/`` under `dest` (``git archive``); returns `dest`."""
    with tarfile.open(fileobj=BytesIO(git(REPO, "archive", "--format=tar", sha, "dqnlib"))) as tar:
        tar.extractall(dest, filter="data")
    return dest


def train(root: Path, name: str, steps: int, run_dir: Path, cwd: Path) -> dict[str, Any]:
    """Train run `name` into `run_dir` with the dqnlib under `root`, in a child process."""
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    paths = [str(root), *(p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p)]
    env = {**os.environ, **CHILD_ENV, "PYTHONPATH": os.pathsep.join(paths)}
    command = [sys.executable, "-c", BOOT, str(root), *run_args(name, steps, run_dir)]
    start = time.perf_counter()
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    tail = (done.stderr.strip() or done.stdout.strip()).splitlines()[-1:]
    return {"rc": done.returncode, "seconds": time.perf_counter() - start,
            "dqnlib": done.stdout.split("\n", 1)[0].strip() or None,
            "error": tail[0] if done.returncode and tail else ""}  # fmt: skip


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """The leaves of nested dicts / lists / tuples, keyed by their path (``/a/b/0/c``)."""
    if not isinstance(value, Mapping | list | tuple):
        return {prefix: value}
    items = value.items() if isinstance(value, Mapping) else enumerate(value)
    return {key: leaf for k, v in items for key, leaf in flatten(v, f"{prefix}/{k}").items()}


def tensor_diff(a: torch.Tensor, b: torch.Tensor) -> float:
    """0.0 when `a` and `b` are equal bit for bit; else their max abs difference (inf when
    dtype or shape differ or where one is NaN; the smallest float for -0.0 against 0.0)."""
    if a.dtype != b.dtype or a.shape != b.shape:
        return math.inf
    if torch.equal(a.reshape(-1).view(torch.uint8), b.reshape(-1).view(torch.uint8)):
        return 0.0
    diff = torch.where(a.isnan() & b.isnan(), 0.0, (a.double() - b.double()).abs())
    return max(float(diff.nan_to_num(nan=math.inf).max()), math.ulp(0.0))


def moved_keys(leaves: dict[str, Any]) -> dict[str, Any]:
    """Flattened leaves with each config key of ``MOVED`` at its 0.3 path."""
    out = {}
    for key, value in leaves.items():
        head, sep, tail = key.rpartition("/config/")
        out[f"{head}{sep}{MOVED.get(tail, tail)}" if sep else key] = value
    return out


def compare_leaves(a: Mapping[str, Any], b: Mapping[str, Any]) -> Diff:
    """Compare two state dicts (or any nested payloads) leaf by leaf: tensors bit for bit
    (differing ones listed first), plain values with ``==`` (keys naming clock time skipped,
    and a leaf only ``a`` holds under a path of ``ADDED``)."""
    left, right = moved_keys(flatten(a)), moved_keys(flatten(b))
    result, tensors, plain = Diff(), [], []
    for key in sorted(set(left) | set(right)):
        if key not in right and any(fnmatchcase(f"{key}/", f"*{added}/*") for added in ADDED):
            continue  # a record the newer version adds
        x, y = left.get(key), right.get(key)
        if isinstance(x, torch.Tensor) or isinstance(y, torch.Tensor):
            result.tensors += 1
            both = isinstance(x, torch.Tensor) and isinstance(y, torch.Tensor)
            diff = tensor_diff(x, y) if both else math.inf
            if diff > 0:
                tensors.append(key)
                result.max_diff = max(result.max_diff, diff)
        elif not any(word in key.rsplit("/", 1)[-1] for word in VOLATILE):
            result.plain += 1
            if not (key in left and key in right and (x == y or (x != x and y != y))):
                plain.append(key)
    result.differing = (*tensors, *plain)
    return result


def layout_0_3(payload: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint payload of the 0.2.0 trainer-state layout under 0.3.0's keys: the replay
    schedule's next step out of the counters, the collector (or a distributed run's learner,
    shards, actors and progress) under ``source``; any other payload as it is."""
    if payload.get("version") != "0.2.0":
        return payload
    out = dict(payload, version="0.3.0", state=dict(payload["state"]))
    schedule = {"next_update_step": out["state"].pop("next_update_step")}
    learner = payload.get("extra", {}).get("config", {}).get("learner", {})
    if learner.get("name") == "rollout":  # PQN's rollout schedule keeps no state of its own
        schedule = {}
    if out.pop("distributed", False):
        parts = ("learner", "shards", "actors", "progress")
        out.update(source={k: out.pop(k) for k in parts}, schedule=None, agent=None, replay=None)
    else:
        out.update(source=out.pop("collector"), schedule=schedule)
    out["distributed"] = bool(payload.get("distributed"))
    _drop_unused_replay_windows(out)
    return out


def _drop_unused_replay_windows(node: Any) -> None:
    """0.2.0's replays held an n-step accumulator for their own ``add``, never used in a
    trainer's run (the collector's is the one in use); 0.3.0's replays hold none. Removed
    where it is unused (no spec, no pending window), so a used one still shows as a
    difference."""
    if isinstance(node, list):
        for value in node:
            _drop_unused_replay_windows(value)
    if not isinstance(node, dict):
        return
    for key, value in node.items():
        if key != "replay" or not isinstance(value, dict):
            _drop_unused_replay_windows(value)
            continue
        for holder in (value, value.get("main")):
            windows = holder.get("accumulator") if isinstance(holder, dict) else None
            if isinstance(windows, dict) and windows["spec"] is None and not windows["pending"]:
                del holder["accumulator"]


def load(path: Path | None) -> dict[str, Any]:
    """A torch file read with ``weights_only=True`` (model.pt's JSON meta parsed, a 0.2.0
    checkpoint in 0.3.0's layout); {} if none."""
    found = path is not None and path.is_file()
    payload = torch.load(path, map_location="cpu", weights_only=True) if found else {}
    payload = layout_0_3(payload)
    return payload | {"meta": json.loads(payload["meta"])} if "meta" in payload else payload


def read_csv(path: Path, leave_out: str | None = None) -> list[list[str]]:
    """The CSV's header and rows, without the clock-time columns (and ``leave_out``); [] when
    absent."""
    rows = list(csv.reader(path.read_text().splitlines())) if path.is_file() else [[]]
    keep = [
        i for i, col in enumerate(rows[0])
        if not any(w in col for w in VOLATILE) and col != leave_out
    ]  # fmt: skip
    return [[row[i] for i in keep if i < len(row)] for row in rows]


def compare_runs(a: Path, b: Path, run: str = "") -> dict[str, Any]:
    """Compare two run directories: model.pt, the newest checkpoint, the CSV logs (a column
    ``EXPECTED`` names for ``run`` left out)."""
    model = compare_leaves(load(a / "model.pt"), load(b / "model.pt"))
    ckpt = [max((d / "checkpoints").glob("ckpt-*.pt"), default=None) for d in (a, b)]
    checkpoint = compare_leaves(load(ckpt[0]), load(ckpt[1]))
    left_out = {name: EXPECTED.get((run, name), (None, ""))[0] for name in LOGS}
    logs = {
        name: (read_csv(a / name, left_out[name]), read_csv(b / name, left_out[name]))
        for name in LOGS
    }
    differing = ["model.pt missing"] if not model.tensors else []
    differing += [f"model.pt{k}" for k in model.differing]
    differing += [f"checkpoint{k}" for k in checkpoint.differing]
    differing += [name for name, (x, y) in logs.items() if x != y]
    first = "".join(differing[:1]) + (f" (+{len(differing) - 1} more)" if differing[1:] else "")
    return {"model_tensors": model.tensors, "checkpoint_tensors": checkpoint.tensors,
            "plain_values": model.plain + checkpoint.plain,
            "episodes": max(len(logs["episodes.csv"][0]) - 1, 0),
            "episodes_identical": "episodes.csv" not in differing, "identical": not differing,
            "max_abs_diff": model.max_diff, "checkpoint_max_abs_diff": checkpoint.max_diff,
            "first_difference": first}  # fmt: skip


def run_all(args: argparse.Namespace, sha: str, scratch: Path) -> list[dict[str, Any]]:
    """Train every selected run on both trees (`args.jobs` children at once) and compare."""
    trees = {"tree": scratch / "tree-src", "commit": export_tree(sha, scratch / "commit-src")}
    jobs = [(name, side, scratch / side / name) for name in args.only for side in trees]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(train, trees[s], n, args.steps, d, scratch) for n, s, d in jobs]
        done = {job[:2]: future.result() for job, future in zip(jobs, futures, strict=True)}
    rows = []
    for name in args.only:
        tree, commit = done[name, "tree"], done[name, "commit"]
        row = {k: math.inf if k.endswith("max_abs_diff") else 0 for k in COLUMNS} | {"run": name}
        row["args"] = " ".join(run_args(name, args.steps, Path("D")))
        row["seconds"] = f"{tree['seconds']:.0f} / {commit['seconds']:.0f}"
        row["dqnlib"] = {str(t["dqnlib"]).replace(str(scratch), "$TMP") for t in (tree, commit)}
        failed = [f"{side} run failed (rc {t['rc']}): {t['error']}"
                  for side, t in (("tree", tree), ("commit", commit)) if t["rc"]]  # fmt: skip
        if failed:
            row.update(identical=False, episodes_identical=False, first_difference=failed[0])
        else:
            row.update(compare_runs(scratch / "tree" / name, scratch / "commit" / name, name))
        print(f"{name}:", "identical" if row["identical"] else "DIFFERENT", row["first_difference"])
        rows.append(row)
    return rows


def cell(row: dict[str, Any], column: str) -> str:
    """One markdown table cell of `row`."""
    value = row[column]
    if isinstance(value, bool | float):  # identical yes / no; a max abs diff
        return f"{value:.3g}" if isinstance(value, float) else "yes" if value else "**no**"
    text = f"`{value}`" if column == "args" else str(value) if value != "" else "-"
    return text.replace("|", "\\|")


def write_results(rows: list[dict[str, Any]], header: dict[str, str], out: Path, tag: str) -> Path:
    """Write ``TAG.md`` (`header`'s lines, then the table) and ``TAG.csv``; returns the .md."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / f"{tag}.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, list(COLUMNS), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    lines = [f"# Bit for bit: {header['tree']} against {header['commit']}", ""]
    lines += [f"- {key}: {value}" for key, value in header.items()] + [""]
    lines += ["| " + " | ".join(COLUMNS.values()) + " |", "|---" * len(COLUMNS) + "|"]
    lines += ["| " + " | ".join(cell(row, c) for c in COLUMNS) + " |" for row in rows]
    (out / f"{tag}.md").write_text("\n".join(lines) + "\n")
    return out / f"{tag}.md"


def describe(tree: Path, copy: Path) -> str:
    """`tree`'s HEAD and whether its dqnlib/ differs from it (in a git tree), and a hash of the
    files of `copy`'s dqnlib/ (less __pycache__), which changes with any of them."""
    files = [p for p in sorted((copy / "dqnlib").rglob("*")) if "__pycache__" not in p.parts]
    blob = b"".join(bytes(p.relative_to(copy)) + p.read_bytes() for p in files if p.is_file())
    try:
        head, dirty = git(tree, "rev-parse", "--short", "HEAD"), git(tree, "status", "-s", "dqnlib")
        state = f"HEAD {head.decode().strip()}{' + uncommitted changes' if dirty.strip() else ''}"
    except (RuntimeError, OSError):
        state = "not a git work tree"
    return f"{state}; dqnlib/ files sha256 {hashlib.sha256(blob).hexdigest()[:12]}"


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, run, write the results; 0 if all identical, 1 if not."""
    prog, raw = "python -m benchmarks.bitwise", argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=raw)
    parser.add_argument("--commit", default=DEFAULT_COMMIT, help="the commit to compare against")
    parser.add_argument("--steps", type=int, default=2000, help="env steps of each run")
    parser.add_argument("--only", nargs="+", choices=list(RUNS), default=list(RUNS))
    parser.add_argument("--tree", default=str(REPO), help="the tree whose dqnlib/ is compared")
    parser.add_argument("--jobs", type=int, default=2, help="children training at once")
    parser.add_argument("--out", default=str(REPO / "benchmarks" / "results"))
    parser.add_argument("--keep", default=None, help="copy the run directories here")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.jobs < 1 or not (Path(args.tree) / "dqnlib").is_dir():
        parser.error("--steps and --jobs must be >= 1, and --tree a directory holding dqnlib/")
    sha = git(REPO, "rev-parse", "--verify", f"{args.commit}^{{commit}}").decode().strip()
    tree, scratch = Path(args.tree).resolve(), Path(tempfile.mkdtemp(prefix="dqnlib-bitwise-"))
    try:
        start, skip = time.perf_counter(), shutil.ignore_patterns("__pycache__")
        shutil.copytree(tree / "dqnlib", scratch / "tree-src" / "dqnlib", ignore=skip)
        state = describe(tree, scratch / "tree-src")
        rows = run_all(args, sha, scratch)
        if args.keep:
            shutil.copytree(scratch, args.keep, dirs_exist_ok=True)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    seconds, same = time.perf_counter() - start, all(r["identical"] for r in rows)
    header = {
        "tree": "the working tree" if tree == REPO else f"`{tree}`",
        "commit": f"`{sha[:7]}` ({sha})",
        "compared": "tensors of model.pt and the final checkpoint, bit for bit; `D`: the run dir",
        "tree state (at the start)": state,
        "dqnlib imported": ", ".join(sorted(set().union(*(r["dqnlib"] for r in rows)))),
        "versions": f"python {sys.version.split()[0]}, torch {torch.__version__}",
        "total wall time": f"{seconds:.0f} s ({args.jobs} children at a time)",
        "all identical": "yes" if same else "**no**",
        "added by the tree": "; ".join(f"`{key}`: {why}" for key, why in ADDED.items()),
        "left out by design": "; ".join(
            f"{run} {log} column `{column}`: {why}"
            for (run, log), (column, why) in EXPECTED.items()
        )
        or "nothing",
    }
    summary = f"{sum(r['identical'] for r in rows)}/{len(rows)} identical in {seconds:.0f} s"
    print(write_results(rows, header, Path(args.out), f"bitwise-{sha[:7]}"), summary)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
