"""The experiment commands of the CLI: ``dqnlib seeds | experiment | compare | tune``."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dqnlib.cli.common import CLIError, add_imports, import_modules, positive
from dqnlib.registry.imports import missing_modules

if TYPE_CHECKING:
    from dqnlib.experiments import ExperimentSpec


def _run_spec(
    spec: ExperimentSpec, exp_dir: Path, args: argparse.Namespace, only: Sequence[str] = ()
) -> int:
    from dqnlib.experiments import run_experiment

    try:
        results = run_experiment(spec, exp_dir, jobs=args.jobs, only=only, ray=args.ray)
    except KeyboardInterrupt:
        print(
            f"interrupted: the same command carries on (finished runs are kept, the others "
            f"resume from their checkpoints) -> {exp_dir}",
            file=sys.stderr,
        )
        return 130
    failed = [r for r in results if r.status == "failed"]
    counts = {s: sum(r.status == s for r in results) for s in ("finished", "diverged", "skipped")}
    print(
        f"done: {counts['finished']} trained, {counts['diverged']} stopped by the divergence "
        f"guard, {counts['skipped']} finished earlier, {len(failed)} failed -> {exp_dir}"
        f"\n  compare: dqnlib compare {exp_dir}"
    )
    for result in failed:
        print(f"  failed: {result.run.key}: {result.message}", file=sys.stderr)
    return 1 if failed else 0


def _add_ray(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--ray",
        nargs="?",
        const="local",
        metavar="ADDRESS",
        help="run the runs as Ray tasks: on a local Ray, or on the cluster at ADDRESS (auto or "
        "ray://host:port; the experiment directory must be on shared storage); needs "
        "dqnlib[distributed]",
    )


def cmd_seeds(args: argparse.Namespace) -> int:
    from dqnlib.experiments import single_condition

    imports = import_modules(args.imports or [])
    preset = args.preset
    if preset and preset.endswith(".json"):
        preset = str(Path(preset).resolve())
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    spec = single_condition(
        args.env_id,
        preset,
        list(seeds),
        steps=args.steps,
        overrides=args.set or [],
        imports=imports,
        name=args.name,
    )
    return _run_spec(spec, Path(args.out or Path("experiments") / spec.name), args)


def _file_imports(named: Sequence[str], args: argparse.Namespace, path: str) -> list[str]:
    """The modules of the command line's ``--import`` (imported here, the runs import them
    too); a file's ``imports`` are never imported because the file says so: each must be given
    with ``--import`` (by name, in any form)."""
    missing = missing_modules(named, args.imports or [])
    if missing:
        flags = " ".join(f"--import {form}" for form in missing)
        raise CLIError(
            f"{path} lists imports {', '.join(missing)}: a file never imports code, pass "
            f"{flags} on the command line if you trust the module"
        )
    return import_modules(args.imports or [])


def cmd_experiment(args: argparse.Namespace) -> int:
    from dqnlib.experiments import load_spec

    spec = load_spec(args.file)
    spec = dataclasses.replace(spec, imports=tuple(_file_imports(spec.imports, args, args.file)))
    only = [name for text in args.only or [] for name in text.split(",") if name]
    return _run_spec(spec, Path(args.out or Path("experiments") / spec.name), args, only)


def cmd_compare(args: argparse.Namespace) -> int:
    from dqnlib.experiments.compare import compare, format_number

    result = compare(
        args.exp_dirs,
        out=args.out,
        axis=args.by,
        band=args.band,
        threshold=args.threshold,
        window=args.window,
        reps=args.reps,
    )
    hidden = ("evaluated", "note")
    shown = [c for c in result.table.columns if not c.endswith(" ci") and c not in hidden]
    table = result.table[shown].copy()
    for column in [c for c in result.table.columns if c.endswith(" ci")]:
        table[column.removesuffix(" ci")] = [
            f"{format_number(v)} {ci}"
            for v, ci in zip(
                result.table[column.removesuffix(" ci")], result.table[column], strict=True
            )
        ]
    with pd_options():
        print(table.to_string(index=False))
    print(
        "(IQM and mean over seeds with 95% stratified-bootstrap confidence intervals; "
        "final return: the last greedy evaluation)"
    )
    if "note" in result.table:
        for env, condition, note in result.table[["env", "condition", "note"]].dropna().values:
            print(f"  {env} {condition}: {note}")
    for key in result.left_out:
        print(f"  not finished, left out: {key}")
    for path in result.files:
        print(f"  wrote {path}")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise CLIError("dqnlib tune needs Optuna: pip install 'dqnlib[experiments]'") from None
    from dqnlib.experiments.space import default_space, read_space
    from dqnlib.experiments.tune import TuneSettings, tune

    imports = import_modules(args.imports or [])
    preset = args.preset
    if preset and preset.endswith(".json"):
        preset = str(Path(preset).resolve())
    space = read_space(args.space) if args.space else default_space(args.steps)
    first = args.first_seed
    settings = TuneSettings(
        env_id=args.env_id,
        steps=args.steps,
        space=space,
        preset=preset,
        seeds=tuple(range(first, first + args.seeds_per_trial)),
        overrides=tuple(args.set or ()),
        objective=args.objective,
        pruner=args.pruner,
        pruner_startup=args.pruner_startup,
        pruner_warmup=args.pruner_warmup,
        sampler_seed=args.sampler_seed,
        imports=tuple(imports),
    )
    out = Path(args.out or Path("studies") / f"{args.env_id.replace('/', '_')}-{args.steps}")
    try:
        tune(settings, out, args.trials, jobs=args.jobs, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(
            f"interrupted: the same command resumes the study from its storage -> {out}",
            file=sys.stderr,
        )
        return 130
    return 0


def pd_options() -> object:
    """pandas printing wide tables on one line per row."""
    import pandas as pd

    return pd.option_context("display.width", 250, "display.max_columns", 50)


def add_experiment_commands(sub: Any) -> None:
    """Add the four commands to the CLI's subparsers."""
    seeds = sub.add_parser(
        "seeds",
        help="train one preset over many seeds in parallel, as one experiment directory",
        description="Train seeds FIRST..FIRST+N-1 of one preset, JOBS at a time, into "
        "EXP_DIR/runs/ENV/PRESET/seed-S. Rerun the command to carry on: finished runs are "
        "skipped, broken ones resume from their checkpoints; more --seeds adds seeds.",
    )
    seeds.add_argument("env_id", help="a registered gymnasium id, e.g. CartPole-v1")
    seeds.add_argument("--preset", help="preset name or a .json file")
    seeds.add_argument("--seeds", type=positive, default=5, help="how many seeds (default 5)")
    seeds.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    seeds.add_argument("--steps", type=positive, help="env steps per run (train.total_steps)")
    seeds.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config field of every run (repeatable)",
    )
    seeds.add_argument("--jobs", type=positive, default=1, help="runs at a time (default 1)")
    _add_ray(seeds)
    seeds.add_argument("--name", help="experiment name (default ENV-PRESET)")
    seeds.add_argument("--out", help="experiment directory (default experiments/NAME)")
    add_imports(seeds)
    seeds.set_defaults(func=cmd_seeds)

    experiment = sub.add_parser(
        "experiment",
        help="run an experiment file (conditions x seeds x envs) in parallel, resumably",
        description="Run every (env, condition, seed) of a TOML or JSON experiment file, JOBS "
        "at a time, into one experiment directory; rerun to carry on (see docs/experiments.md).",
    )
    experiment.add_argument("file", help="the experiment file (.toml or .json)")
    experiment.add_argument("--jobs", type=positive, default=1, help="runs at a time")
    _add_ray(experiment)
    experiment.add_argument("--out", help="experiment directory (default experiments/NAME)")
    experiment.add_argument(
        "--only",
        action="append",
        metavar="CONDITION[,CONDITION]",
        help="train only the runs of these conditions (repeatable)",
    )
    add_imports(experiment)
    experiment.set_defaults(func=cmd_experiment)

    comp = sub.add_parser(
        "compare",
        help="compare the conditions of experiment directories: curves, IQM table, profiles",
        description="Curves by env step (or episode) with a band over seeds, and per condition "
        "the final greedy return, the area under the evaluation curve and the steps to a "
        "threshold as IQM and mean with 95% stratified-bootstrap CIs; writes PNG and CSV.",
    )
    comp.add_argument("exp_dirs", nargs="+", metavar="EXP_DIR", help="experiment directories")
    comp.add_argument("--by", choices=("step", "episode"), default="step", help="x axis")
    comp.add_argument(
        "--band",
        choices=("iqr", "minmax", "ci"),
        default="iqr",
        help="band over seeds: 25-75%% (with the median), min-max or the 95%% "
        "bootstrap CI of the mean (with the mean); default iqr",
    )
    comp.add_argument(
        "--threshold",
        type=float,
        help="return for 'steps to threshold' (default: the env's "
        "reward_threshold, e.g. 475 for CartPole-v1)",
    )
    comp.add_argument(
        "--window",
        type=positive,
        default=20,
        help="trailing mean of training episodes (default 20)",
    )
    comp.add_argument("--reps", type=positive, default=2000, help="bootstrap replicates")
    comp.add_argument("--out", help="directory for the outputs (default: the first EXP_DIR)")
    comp.set_defaults(func=cmd_compare)

    tun = sub.add_parser(
        "tune",
        help="search hyperparameters with Optuna (TPE, pruning); export the best as a preset",
        description="Tune ENV with Optuna: each trial trains the preset with sampled values for "
        "--steps env steps and is scored on its evaluation curve; pruned on it as it goes. "
        "Rerun the command to resume (the storage is in the study directory). Needs "
        "dqnlib[experiments].",
    )
    tun.add_argument("env_id", help="a registered gymnasium id")
    tun.add_argument("--trials", type=positive, required=True, help="trials in the study")
    tun.add_argument("--steps", type=positive, required=True, help="env steps per trial")
    tun.add_argument(
        "--space",
        help="search space file (.json/.toml; default: lr, gamma, "
        "target period, batch, n-step, network size, exploration, train_every)",
    )
    tun.add_argument("--preset", help="the preset the trials start from (name or .json)")
    tun.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="fixed override of every trial (repeatable)",
    )
    tun.add_argument("--jobs", type=positive, default=1, help="trials at a time (processes)")
    tun.add_argument(
        "--seeds-per-trial",
        type=positive,
        default=1,
        help="seeds each trial trains (score: their mean; pruning: the first's)",
    )
    tun.add_argument("--first-seed", type=int, default=0, help="the first seed of each trial")
    tun.add_argument(
        "--objective",
        choices=("area", "final"),
        default="area",
        help="area: the evaluation curve's mean level (default); final: the last evaluation",
    )
    tun.add_argument("--pruner", choices=("median", "halving", "none"), default="median")
    tun.add_argument(
        "--pruner-startup",
        type=int,
        default=2,
        help="trials finished before pruning starts (default 2)",
    )
    tun.add_argument(
        "--pruner-warmup",
        type=float,
        default=0.25,
        help="share of the budget before a trial can be pruned (default 0.25)",
    )
    tun.add_argument("--sampler-seed", type=int, default=0, help="TPE's seed")
    tun.add_argument("--out", help="study directory (default studies/ENV-STEPS)")
    tun.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_imports(tun)
    tun.set_defaults(func=cmd_tune)
