"""Command line: ``python -m benchmarks run --suite quick|full [--only NAME]`` and ``list``."""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

from benchmarks import (
    acting,
    distributed,
    qr_update,
    recurrent,
    replay_throughput,
    solve,
    update_throughput,
    vector_envs,
)
from benchmarks.budgets import SUITES, Budget
from benchmarks.harness import Comparison, run_comparison

RESULTS = Path(__file__).parent / "results"
GROUPS: dict[str, Callable[[Budget], list[Comparison]]] = {
    "replay": replay_throughput.comparisons,
    "update": lambda budget: [
        *update_throughput.comparisons(budget),
        *qr_update.comparisons(budget),
    ],
    "solve": solve.comparisons,
    "vector": vector_envs.comparisons,
    "acting": acting.comparisons,
    "distributed": distributed.comparisons,
    "recurrent": recurrent.comparisons,
}


def select(budget: Budget, only: Sequence[str] | None) -> list[tuple[str, Comparison]]:
    """(group, comparison) pairs; `only` keeps those whose group or name is listed."""
    chosen = [(g, c) for g, build in GROUPS.items() for c in build(budget)]
    if not only:
        return chosen
    known = {g for g, _ in chosen} | {c.name for _, c in chosen}
    unknown = sorted(set(only) - known)
    if unknown:
        raise ValueError(f"--only: unknown {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    return [(g, c) for g, c in chosen if g in only or c.name in only]


def run(suite: str, only: Sequence[str] | None, out: Path, threads: int | None) -> list[Path]:
    """Run the selected comparisons of `suite` and write the result files; returns their paths."""
    import torch

    from benchmarks.machine import machine_record
    from benchmarks.report import write_all

    budget = SUITES[suite]
    chosen = select(budget, only)
    previous_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        machine = {**machine_record(), "suite": suite, "only": list(only or [])}
        tag = suite if not only else f"{suite}-{'-'.join(only)}"
        partial = out / f"{tag}.partial"  # the rounds done so far, in case the run is stopped
        results: list = []
        for group, comparison in chosen:
            rounds = budget.solve_seeds if group == "solve" else budget.rounds
            print(f"{comparison.name}: {len(comparison.contenders)} contenders, {rounds} rounds")

            def keep(so_far, done=tuple(results)) -> None:
                write_all([*done, so_far], machine, partial, tag, plots=False)

            results.append(run_comparison(comparison, rounds, on_round=keep))
    finally:
        torch.set_num_threads(previous_threads)
    written = write_all(results, machine, out, tag)
    shutil.rmtree(partial, ignore_errors=True)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line; exit code 2 on bad arguments."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run_parser = sub.add_parser("run", help="run a suite and write benchmarks/results/")
    run_parser.add_argument("--suite", choices=sorted(SUITES), default="quick")
    run_parser.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        help="comparison names or groups "
        "(replay, update, solve, vector, acting, distributed, recurrent)",
    )
    run_parser.add_argument("--out", type=Path, default=RESULTS, help="results folder")
    run_parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    list_parser = sub.add_parser("list", help="list the comparisons and their contenders")
    list_parser.add_argument("--suite", choices=sorted(SUITES), default="quick")
    args = parser.parse_args(argv)
    if args.command == "list":
        for group, comparison in select(SUITES[args.suite], None):
            names = ", ".join(c.name for c in comparison.contenders)
            print(f"{group:7s} {comparison.name}: {names}")
        return 0
    if args.threads is not None and args.threads < 1:
        parser.error("--threads must be >= 1")
    try:
        paths = run(args.suite, args.only, args.out, args.threads)
    except ValueError as exc:
        parser.error(str(exc))
    for path in paths:
        print(path)
    return 0
