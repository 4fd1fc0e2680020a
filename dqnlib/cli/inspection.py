"""The commands that look at runs and presets: ``eval``, ``plot``, ``presets``, ``unlock``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from dqnlib.cli.common import CLIError, add_imports, import_modules, positive, require_imports
from dqnlib.presets import available_presets, known_env, resolve_config


def cmd_unlock(args: argparse.Namespace) -> int:
    """``dqnlib unlock``: remove a run directory's lock.

    Args:
        args: The parsed command line (``run_dir``, ``force``).

    Returns:
        0.
    """
    from dqnlib.run.lock import break_lock

    holder = break_lock(args.run_dir, force=args.force)
    print(
        f"removed the lock of {args.run_dir}" + (f" (held by {holder})" if holder else "")
        if holder is not None
        else f"{args.run_dir} has no lock"
    )
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """``dqnlib eval``: greedy episodes of a run's ``model.pt`` (``--best``: ``model_best.pt``),
    and their mean return.

    Args:
        args: The parsed command line (``run_dir``, ``episodes``, ``seed``, ``best``,
            ``imports``).

    Returns:
        0.

    Raises:
        CLIError: If the run directory does not exist or a module of the run is not imported.
    """
    from dqnlib.builders import make_env
    from dqnlib.evaluation import evaluate, greedy_policy
    from dqnlib.model_io import load_model, needed_imports, read_record

    imports = import_modules(args.imports or [])
    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise CLIError(f"run directory {run_dir} does not exist")
    model = run_dir / ("model_best.pt" if args.best else "model.pt")
    if args.best and not model.is_file():
        raise CLIError(
            f"{run_dir} has no model_best.pt: only a run with evaluation on and no early stop "
            "keeps its best evaluated networks (eval.keep_best)"
        )
    require_imports(read_record(model).imports, imports, str(model), needed_imports(model))
    network, config = load_model(model)
    env = make_env(config.env_id, **config.env_kwargs)
    returns = evaluate(greedy_policy(network), env, args.episodes, seed=args.seed)
    print(
        f"{config.env_id}: mean return {np.mean(returns):.1f} +- {np.std(returns):.1f} over "
        f"{args.episodes} greedy episodes (min {min(returns):.1f}, max {max(returns):.1f})"
    )
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``dqnlib plot``: the episode returns of runs in one figure.

    Args:
        args: The parsed command line (``run_dirs``, ``output``, ``window``, ``title``).

    Returns:
        0.

    Raises:
        CLIError: If a run directory does not exist.
    """
    from dqnlib.visual.plots import plot_runs

    for run_dir in args.run_dirs:
        if not Path(run_dir).is_dir():
            raise CLIError(f"run directory {run_dir} does not exist")
    out = plot_runs(args.run_dirs, args.output, window=args.window, title=args.title, by=args.by)
    print(f"wrote {out}")
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    """``dqnlib presets``: list an env's presets, or print one resolved (``--show``).

    Args:
        args: The parsed command line (``env_id``, ``show``, ``imports``).

    Returns:
        0.

    Raises:
        CLIError: If the env id is unknown, or an ``--import`` module fails to import.
    """
    import_modules(args.imports or [])
    if not known_env(args.env_id):
        raise CLIError(
            f"unknown environment {args.env_id!r}: not a gymnasium id, a pixel id or one with "
            f"presets (an env of your own: --import the module that registers it)"
        )
    if args.show:
        print(json.dumps(resolve_config(args.env_id, args.show).to_dict(), indent=2))
    else:
        print("\n".join(available_presets(args.env_id)))
    return 0


def add_inspection_commands(sub: Any) -> None:
    """Add ``eval``, ``plot``, ``presets`` and ``unlock`` to the CLI's subcommands.

    Args:
        sub: The subparsers of the ``dqnlib`` parser.
    """
    ev = sub.add_parser(
        "eval",
        help="evaluate a trained run's greedy policy",
        description="Run greedy episodes with RUN_DIR/model.pt (the final networks) and print "
        "the mean return.",
    )
    ev.add_argument("run_dir", help="a run directory written by `dqnlib train`")
    ev.add_argument("--episodes", type=positive, default=20, help="episodes to play (default 20)")
    ev.add_argument("--seed", type=int, default=12345, help="seed of the first reset")
    ev.add_argument(
        "--best",
        action="store_true",
        help="play RUN_DIR/model_best.pt: the networks of the run's best evaluation",
    )
    add_imports(ev)
    ev.set_defaults(func=cmd_eval)

    plot = sub.add_parser(
        "plot",
        help="plot score per episode (several runs: mean and spread)",
        description="Per-episode score and its moving average, with greedy evaluations marked. "
        "Several runs: their mean and min-max band, cut to the shortest run; to "
        "compare seeds and conditions by env step with confidence intervals, use dqnlib compare.",
    )
    plot.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories")
    plot.add_argument("-o", "--output", default="episodes.png", help="PNG file to write")
    plot.add_argument(
        "--window", type=positive, default=20, help="moving-average window (episodes)"
    )
    plot.add_argument("--title", help="figure title")
    plot.add_argument(
        "--by",
        choices=("step", "episode"),
        default="step",
        help="x axis: env step (default) or training episode",
    )
    plot.set_defaults(func=cmd_plot)

    presets = sub.add_parser(
        "presets", help="list presets for an env id", description="List or show presets."
    )
    presets.add_argument("env_id", nargs="?", default="CartPole-v1", help="environment id")
    presets.add_argument("--show", metavar="PRESET", help="print the resolved config of a preset")
    add_imports(presets)
    presets.set_defaults(func=cmd_presets)

    unlock = sub.add_parser(
        "unlock",
        help="remove a run directory's lock left by a process that cannot release it",
        description="Remove RUN_DIR/.lock. Refused while a live process holds it, unless --force "
        "(for a lock on a network filesystem whose holder is on another machine or gone; a "
        "holder running on this machine is never forced out: stop it first).",
    )
    unlock.add_argument("run_dir", help="the run directory")
    unlock.add_argument(
        "--force", action="store_true", help="remove it while held from another machine"
    )
    unlock.set_defaults(func=cmd_unlock)
