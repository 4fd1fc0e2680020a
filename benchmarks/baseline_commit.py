"""The working tree against an old commit of dqnlib, paired in one run of the harness.

    python -m benchmarks.baseline_commit [--commit 36f4641] [--rounds 9] [--updates 500]
                                         [--fill 10000] [--steps 3000] [--learning-starts 500]
                                         [--train-presets dueling-ddqn ...]
                                         [--collect-envs 1 8] [--collect-steps 20000]
                                         [--only NAME ...]
                                         [--set KEY=VALUE ...] [--set-current KEY=VALUE ...]

Two versions of a package named dqnlib cannot be imported in one process, so each contender
runs in a persistent child process (`version_worker.py`, started before the rounds, untimed;
the same one serves its contender in both comparisons) whose ``PYTHONPATH`` is its tree: the
working tree for ``dqnlib``, a copy of the commit's ``dqnlib/`` (``git archive``, into a
temporary directory removed afterwards) for ``dqnlib@COMMIT``. Each trial sends one request
over the pipe and reads back the measurement the child timed, so rounds stay interleaved
(A B C, A B C, ...). Torch threads are 1 in every child, as the configs set.

- ``baseline_update_throughput``: ``trainer.agent.update()`` calls/s on the CartPole MLP
  (4-256-256-2, DQN target, batch 64, fused Adam at lr 2.3e-3, clip 10, hard target sync every
  1,000, uniform replay of 100k filled with ``--fill`` CartPole transitions), the setup of
  `update_throughput` built through the config, beside that comparison's
  ``torch-floor-fused-adam-flush`` floor (its own child, the working tree's code).
- ``baseline_cartpole_env_steps`` (``_PRESET`` for each further ``--train-presets``): env
  steps/s of ``trainer.run()`` with learning, preset ``dueling-ddqn`` (or the one named),
  ``--steps`` steps with ``--learning-starts``, evaluation, early stopping and checkpoints
  off; round r trains seed r in both versions.
- ``baseline_acting_xN`` (each ``--acting-envs`` N): ``agent.act`` calls/s at batch N, the
  CartPole ``dueling-ddqn`` network at epsilon 0.05, as `benchmarks.acting` times it.
- ``baseline_collect_xN`` (each ``--collect-envs`` N): env steps/s of ``trainer.run()``
  collecting only, N sync CartPole envs, preset ``dueling-ddqn`` at epsilon 1 (every action
  random, so the network is never run: the acting comparisons time it), ``--collect-steps``
  steps with learning frozen (``learning_starts`` past the end); round r collects seed r.

Ratios use ``dqnlib`` (the working tree) as the reference. Results:
benchmarks/results/baseline_commit-COMMIT*.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Sequence
from io import BytesIO
from pathlib import Path
from typing import Any

from benchmarks.harness import Comparison, ComparisonResult, Contender, Skip, run_comparison
from benchmarks.version_pool import Pool, remote

REPO = Path(__file__).resolve().parents[1]
DEFAULT_COMMIT = "36f4641"
FLOOR = "torch-floor-fused-adam-flush"
UPDATE_PRESET, TRAIN_PRESET = "dqn", "dueling-ddqn"
QUIET = ("eval.every_steps=0", "early_stop.threshold=null", "checkpoint.every_steps=0")
ACTING_SET = ("seed=0", "exploration.eps_start=0.05", "exploration.eps_end=0.05")
COLLECT_SET = ("exploration.eps_start=1.0", "exploration.eps_end=1.0", "train.vector=sync")


def git(repo: Path, *args: str) -> bytes:
    """Output of ``git -C repo ARGS``; `Skip` when git is missing or the command fails."""
    try:
        done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, check=False)
    except OSError as exc:
        raise Skip(f"git not available: {exc}") from exc
    if done.returncode != 0:
        message = done.stderr.decode(errors="replace").strip().splitlines()
        raise Skip(f"git {' '.join(args)}: {message[-1] if message else done.returncode}")
    return done.stdout


def resolve_commit(commit: str, repo: Path = REPO) -> str:
    """The full hash of `commit` in `repo`; `Skip` when git or the commit is unavailable."""
    return git(repo, "rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}").decode().strip()


def export_tree(sha: str, dest: Path, repo: Path = REPO) -> Path:
    """Write the commit's ``dqnlib/`` under `dest` (``git archive``); returns `dest`."""
    archive = git(repo, "archive", "--format=tar", sha, "dqnlib")
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        if hasattr(tarfile, "data_filter"):
            tar.extractall(dest, filter="data")
        else:  # pragma: no cover (Python before 3.11.4)
            tar.extractall(dest)
    return dest


def paired(
    name: str, text: str, metrics: dict[str, str], contenders: list[Contender]
) -> Comparison:
    """A comparison whose ratios use ``dqnlib`` (the working tree) as the reference."""
    return Comparison(name, text, metrics, contenders, reference="dqnlib")


def comparisons(pool: Pool, trees: dict[str, Path], args: Any) -> list[Comparison]:
    """The update, env-steps and acting comparisons; `trees` maps contender name -> its tree."""
    fill = args.fill
    update_set = [
        "seed=0", "agent.lr=0.0023", "agent.target_update_period=1000",
        "replay.capacity=100000", "replay.n_step=1",
        f"train.total_steps={fill}", f"train.learning_starts={fill + 1}", *QUIET,
    ]  # fmt: skip
    train_set = [f"train.total_steps={args.steps}", f"train.learning_starts={args.learning_starts}"]
    train_set += QUIET
    steps = args.collect_steps  # learning frozen: it would start past the end
    collect_set = [f"train.total_steps={steps}", f"train.learning_starts={steps + 1}"]

    def extra(name: str) -> list[str]:
        return [*args.set, *(args.set_current if name == "dqnlib" else [])]

    update: list[Contender] = []
    train: dict[str, list[Contender]] = {preset: [] for preset in args.train_presets}
    acting: dict[int, list[Contender]] = {n: [] for n in args.acting_envs}
    collect: dict[int, list[Contender]] = {n: [] for n in args.collect_envs}
    for name, tree in trees.items():
        for n, contenders in acting.items():
            prepare_act = {"op": "prepare_act", "preset": TRAIN_PRESET, "num_envs": n}
            prepare_act["overrides"] = [*ACTING_SET, *extra(name)]
            act = {"op": "act", "calls": args.acting_calls}
            contenders.append(Contender(name, remote(pool, name, tree, prepare_act, act)))
        prepare: dict[str, Any] = {"op": "prepare_update", "preset": UPDATE_PRESET}
        prepare["overrides"] = [*update_set, *extra(name)]
        trial = {"op": "update", "updates": args.updates}
        update.append(Contender(name, remote(pool, name, tree, prepare, trial)))
        for n, contenders in collect.items():
            frozen = [*collect_set, f"train.num_envs={n}", *COLLECT_SET, *QUIET, *extra(name)]
            request = {"op": "train", "preset": TRAIN_PRESET, "steps": args.collect_steps}
            request["overrides"] = frozen
            contenders.append(Contender(name, remote(pool, name, tree, None, request)))
        for preset, contenders in train.items():
            run_request: dict[str, Any] = {"op": "train", "preset": preset, "steps": args.steps}
            run_request["overrides"] = [*train_set, *extra(name)]
            contenders.append(Contender(name, remote(pool, name, tree, None, run_request)))
    floor_prepare = {"op": "prepare_floor", "updates": args.updates}
    floor = remote(pool, FLOOR, REPO, floor_prepare, {"op": "floor"}, dqnlib=False)
    update.append(Contender(FLOOR, floor))
    trains = [
        paired(
            "baseline_cartpole_env_steps" + ("" if i == 0 else f"_{preset}"),
            f"CartPole-v1 env steps/s of `trainer.run()` with learning: preset {preset}, "
            f"{args.steps} steps, learning from step {args.learning_starts}, eval, early stop "
            "and checkpoints off; round r trains seed r in every contender.",
            {"env_steps_per_s": "env steps/s"},
            contenders,
        )
        for i, (preset, contenders) in enumerate(train.items())
    ]
    actings = [
        paired(
            f"baseline_acting_x{n}",
            f"`agent.act` calls/s, CartPole dueling network 4-256-256 ({TRAIN_PRESET}), epsilon "
            f"0.05, batch {n}, {args.acting_calls} calls per trial. us per call = 1e6 / rate.",
            {"calls_per_s": "calls/s"},
            contenders,
        )
        for n, contenders in acting.items()
    ]
    collects = [
        paired(
            f"baseline_collect_x{n}",
            f"CartPole-v1 env steps/s of `trainer.run()` collecting only: {n} sync envs, preset "
            f"{TRAIN_PRESET} at epsilon 1 (the network never runs), {args.collect_steps} steps, "
            "learning frozen; round r collects seed r in every contender.",
            {"env_steps_per_s": "env steps/s"},
            contenders,
        )
        for n, contenders in collect.items()
    ]
    return [
        paired(
            "baseline_update_throughput",
            f"`agent.update()` calls/s, CartPole 4-256-256-2 MLP, batch 64, {args.updates} per "
            f"trial, replay filled with {fill} CartPole steps; each contender in its own process "
            f"(torch threads {args.threads}); `{FLOOR}` is update_throughput's fused-Adam floor.",
            {"updates_per_s": "gradient steps/s"},
            update,
        ),
        *trains,
        *actings,
        *collects,
    ]


def run(args: Any) -> list[Path]:
    """Resolve the commit, run the comparisons and write the result files."""
    from benchmarks.machine import machine_record
    from benchmarks.report import write_all

    sha = resolve_commit(args.commit)
    current_root = Path(args.current_root).resolve()
    scratch = Path(tempfile.mkdtemp(prefix="dqnlib-baseline-"))
    trees = {"dqnlib": current_root, f"dqnlib@{sha[:7]}": scratch / "tree"}
    machine = machine_record()
    machine.update(torch_threads=args.threads, baseline_commit=sha)
    machine["working_tree"] = _describe(current_root)
    results: list[ComparisonResult] = []
    try:
        export_tree(sha, scratch / "tree")
        pool = Pool(args.threads, scratch)
        pool.spawn({**trees, FLOOR: REPO})
        try:
            for comparison in comparisons(pool, trees, args):
                if args.only and comparison.name not in args.only:
                    continue
                count = len(comparison.contenders)
                print(f"{comparison.name}: {count} contenders, {args.rounds} rounds")
                results.append(run_comparison(comparison, args.rounds))
                pool.reset()
        finally:
            files = {n: w.info.get("dqnlib_file") for n, w in pool.workers.items()}
            machine["worker_dqnlib"] = files
            pool.close()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    tag = args.tag or f"baseline_commit-{sha[:7]}"
    return write_all(results, machine, Path(args.out), tag, plots=not args.no_plots)


def _describe(root: Path) -> dict[str, object]:
    """HEAD of the tree at `root` and whether it has uncommitted changes (None without git)."""
    try:
        head = git(root, "rev-parse", "HEAD").decode().strip()
        dirty = bool(git(root, "status", "--porcelain", "--untracked-files=no").strip())
    except Skip:
        return {"head": None, "dirty": None}
    return {"head": head, "dirty": dirty}


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line and run; exit code 2 on bad arguments, 3 when git cannot help."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.baseline_commit",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--commit", default=DEFAULT_COMMIT, help="the baseline commit")
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--updates", type=int, default=500, help="updates per timed trial")
    parser.add_argument("--fill", type=int, default=10_000, help="replay fill (env steps)")
    parser.add_argument("--steps", type=int, default=3_000, help="env steps per timed run")
    parser.add_argument("--learning-starts", type=int, default=500)
    parser.add_argument(
        "--train-presets",
        nargs="+",
        default=[TRAIN_PRESET],
        metavar="PRESET",
        help="CartPole presets timed with learning, one comparison each",
    )
    parser.add_argument("--acting-envs", type=int, nargs="*", default=[1, 8], metavar="N",
                        help="batch sizes of the acting comparisons (none: skip them)")  # fmt: skip
    parser.add_argument("--acting-calls", type=int, default=20_000, help="act calls per trial")
    parser.add_argument("--collect-envs", type=int, nargs="*", default=[1, 8], metavar="N",
                        help="env counts of the collect-only comparisons (none: skip)")  # fmt: skip
    parser.add_argument("--collect-steps", type=int, default=20_000, help="steps per collect trial")
    parser.add_argument("--only", nargs="+", default=[], metavar="NAME",
                        help="run only the comparisons of these names")  # fmt: skip
    parser.add_argument("--threads", type=int, default=1, help="torch threads in each child")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override for every dqnlib contender")  # fmt: skip
    parser.add_argument("--set-current", action="append", default=[], metavar="KEY=VALUE",
                        help="override for the working tree only (a renamed key)")  # fmt: skip
    parser.add_argument("--current-root", default=str(REPO), help="the tree measured as dqnlib")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results"))
    parser.add_argument("--tag", default=None, help="file name prefix (default from the commit)")
    parser.add_argument("--no-plots", action="store_true", help="CSV, markdown and machine only")
    args = parser.parse_args(argv)
    sizes = (args.rounds, args.updates, args.fill, args.steps, args.threads, args.acting_calls)
    sizes += (args.collect_steps, *args.acting_envs, *args.collect_envs)
    if min(sizes) < 1 or not 0 <= args.learning_starts < args.steps:
        parser.error("sizes must be >= 1 and 0 <= --learning-starts < --steps")
    try:
        paths = run(args)
    except Skip as exc:
        print(f"cannot run: {exc}", file=sys.stderr)
        return 3
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
