"""Command line: ``dqnlib train | eval | plot | seeds | experiment | compare | tune | presets |
unlock`` (also ``python -m dqnlib``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dqnlib.config import Config
from dqnlib.presets import available_presets, resolve_config
from dqnlib.registry.imports import import_user_module

if TYPE_CHECKING:
    from dqnlib.training.trainer import Trainer

EXIT_USAGE = 2
EXIT_DIVERGED = 3


class CLIError(Exception):
    """A user error: printed as one line, exit code 2."""


def import_modules(names: Sequence[str]) -> list[str]:
    """Import each ``--import`` module (a dotted name, found from the working directory too,
    or a ``.py`` file) so that its envs and parts register; returns the names as given.

    Args:
        names: Dotted module names or ``.py`` paths.

    Returns:
        ``names``, as a list.

    Raises:
        CLIError: If a module fails to import.
    """
    for name in names:
        try:
            import_user_module(name)
        except ImportError as err:
            raise CLIError(f"--import {name}: {err}") from None
    return list(names)


def require_imports(config: Config, given: Sequence[str], what: str) -> None:
    """A run that used ``--import`` modules needs them again; none is imported for it.

    Args:
        config: The run's config (its ``imports``).
        given: The modules imported now.
        what: The run or file, for the message.

    Raises:
        CLIError: If a module of the run is missing.
    """
    missing = [name for name in config.imports if name not in given]
    if missing:
        flags = " ".join(f"--import {name}" for name in missing)
        raise CLIError(f"{what} was trained with modules that are not imported now: add {flags}")


def _default_run_dir(config: Config, preset: str | None) -> Path:
    name = config.env_id.replace("/", "_")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    label = Path(preset).stem if preset and preset.endswith(".json") else preset or "default"
    return Path("runs") / f"{name}-{label}-s{config.seed}-{stamp}"


def _new_config(args: argparse.Namespace, imports: list[str]) -> Config:
    if args.config:
        if args.env_id or args.preset:
            raise CLIError("--config runs a saved config: give no env id or --preset with it")
        from dqnlib.run.resume import RunDirError, load_config

        path = Path(args.config)
        try:
            config = load_config(path.parent) if path.name == "config.json" else None
        except RunDirError as err:
            raise CLIError(str(err)) from None
        if config is None:
            raise CLIError(f"--config {path}: give the config.json of a run")
        if config.objects:
            parts = ", ".join(f"{k} ({v})" for k, v in config.objects.items())
            raise CLIError(f"{path} cannot be rerun: it used parts given as objects: {parts}")
        require_imports(config, imports, str(path))
        data = config.to_dict()
        if args.seed is not None:
            data["seed"] = args.seed
        from dqnlib.config import config_from_dict, merge, parse_override

        if args.steps is not None:
            data = merge(data, {"train": {"total_steps": args.steps}})
        for text in args.set or []:
            data = merge(data, parse_override(text))
        return config_from_dict(data)
    if not args.env_id:
        raise CLIError("give an environment id (e.g. CartPole-v1), --config FILE or --resume DIR")
    config = resolve_config(
        args.env_id, args.preset, seed=args.seed, steps=args.steps, overrides=args.set or []
    )
    config.imports = imports
    return config


def cmd_train(args: argparse.Namespace) -> int:
    """``dqnlib train``: start a run (an env id and preset, or ``--config``) or ``--resume`` one.

    Args:
        args: The parsed command line.

    Returns:
        The exit code: 0, or ``EXIT_DIVERGED`` (3) when the divergence guard stopped the run.

    Raises:
        CLIError: On conflicting or missing arguments, a missing ``--import``, or a run directory
            that is a file.
    """
    from dqnlib.run.lock import RunLock
    from dqnlib.run.resume import load_config

    progress = False if args.no_progress else None
    config = None
    imports = import_modules(args.imports or [])
    if args.resume:
        if args.env_id or args.preset or args.config or args.seed is not None or args.set:
            raise CLIError("--resume uses the run's own config: give only --resume and --steps")
        if args.run_dir:
            raise CLIError("--resume continues RUN_DIR itself: give no --run-dir")
        run_dir = Path(args.resume)
        require_imports(load_config(run_dir), imports, str(run_dir))
    else:
        config = _new_config(args, imports)
        run_dir = Path(args.run_dir) if args.run_dir else _default_run_dir(config, args.preset)
        if run_dir.exists() and not run_dir.is_dir():
            raise CLIError(f"--run-dir {run_dir} is a file, not a directory")
    created = not run_dir.exists()
    try:
        with RunLock(run_dir, command=" ".join(sys.argv)):
            return _start(args, run_dir, config, progress)
    finally:
        if created and run_dir.is_dir() and not any(run_dir.iterdir()):
            run_dir.rmdir()  # a start that failed leaves no empty directory behind


def _start(
    args: argparse.Namespace, run_dir: Path, config: Config | None, progress: bool | None
) -> int:
    """Resume ``run_dir`` (``config`` None) or start ``config`` in it, then train."""
    from dqnlib.build import build_trainer
    from dqnlib.run.resume import resume_trainer

    if config is None:
        trainer, step = resume_trainer(run_dir, total_steps=args.steps, progress=progress)
        print(f"resuming {run_dir} from its checkpoint at env step {step}")
    else:
        trainer = build_trainer(config, run_dir, progress=progress)
        print(
            f"training {config.env_id} ({args.preset or 'default'} preset, seed "
            f"{config.seed}) for {config.train.total_steps} steps -> {run_dir}"
        )
    return _train(trainer, run_dir)


def _train(trainer: Trainer, run_dir: Path) -> int:
    from dqnlib.model_io import save_model
    from dqnlib.training.callbacks import EarlyStopping
    from dqnlib.visual.plots import plot_runs

    config = trainer.config
    close = getattr(trainer, "close", None)  # a distributed run's processes
    try:
        state = trainer.run()
    finally:
        if close is not None:
            close()
    space = trainer.env.single_observation_space
    save_model(trainer.agent.q_network, config, run_dir / "model.pt", space,
               record={"healthy_update": _restored_update(trainer)})  # fmt: skip
    figure = plot_runs([run_dir], run_dir / "episodes.png") if state.episodes else None
    print(
        f"done: {state.step} steps, {state.episodes} episodes, {trainer.agent.num_updates} "
        f"updates in {state.train_seconds:.1f} s (+{state.eval_seconds:.1f} s evaluating)"
    )
    for callback in trainer.callbacks:
        line = callback.summary() if isinstance(callback, EarlyStopping) else None
        if line:
            print(line)
    if state.stop_reason:
        print(f"stopped early: {state.stop_reason}")
    for name in ("episodes", "updates", "eval", "events", "throughput"):
        path = run_dir / f"{name}.csv"
        if path.exists():
            print(f"  {name + '.csv':13s} {path}")
    print(f"  {'config.json':13s} {run_dir / 'config.json'}")
    print(f"  {'model.pt':13s} {run_dir / 'model.pt'}")
    print(f"  {'plot':13s} {figure or 'none (no episode finished)'}")
    if (run_dir / "checkpoints").is_dir():
        print(f"  {'checkpoints':13s} {run_dir / 'checkpoints'}")
    diverged = state.stop_reason is not None and state.stop_reason.startswith("divergence")
    return EXIT_DIVERGED if diverged else 0


def _restored_update(trainer: Trainer) -> int | None:
    """The update whose networks a divergence stop restored (None: the run's last ones)."""
    from dqnlib.training.divergence import DivergenceGuard

    for callback in trainer.callbacks:
        if isinstance(callback, DivergenceGuard) and callback.restored_update is not None:
            return callback.restored_update
    return None


def cmd_unlock(args: argparse.Namespace) -> int:
    """``dqnlib unlock``: remove a run directory's lock.

    Args:
        args: The parsed command line (``run_dir``, ``force``).

    Returns:
        0.
    """
    from dqnlib.run.lock import break_lock

    holder = break_lock(args.run_dir, force=args.force)
    print(f"removed the lock of {args.run_dir}" + (f" (held by {holder})" if holder else "")
          if holder is not None else f"{args.run_dir} has no lock")  # fmt: skip
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    """``dqnlib eval``: greedy episodes of a run's ``model.pt``, and their mean return.

    Args:
        args: The parsed command line (``run_dir``, ``episodes``, ``seed``, ``imports``).

    Returns:
        0.

    Raises:
        CLIError: If the run directory does not exist or a module of the run is not imported.
    """
    from dqnlib.build import make_env
    from dqnlib.evaluation import evaluate, greedy_policy
    from dqnlib.model_io import load_model, read_record

    imports = import_modules(args.imports or [])
    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise CLIError(f"run directory {run_dir} does not exist")
    require_imports(read_record(run_dir / "model.pt"), imports, str(run_dir / "model.pt"))
    network, config = load_model(run_dir / "model.pt")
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
    out = plot_runs(args.run_dirs, args.output, window=args.window, title=args.title)
    print(f"wrote {out}")
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    """``dqnlib presets``: list an env's presets, or print one resolved (``--show``).

    Args:
        args: The parsed command line (``env_id``, ``show``).

    Returns:
        0.
    """
    if args.show:
        print(json.dumps(resolve_config(args.env_id, args.show).to_dict(), indent=2))
    else:
        print("\n".join(available_presets(args.env_id)))
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit code 2), like every other."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _add_imports(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--import",
        dest="imports",
        action="append",
        metavar="MODULE",
        help="import MODULE (a dotted name, looked up from the working directory too, or a "
        ".py file) first, so that the envs and parts it registers can be named; repeatable",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (its help texts are the CLI reference)."""
    from dqnlib.cli.experiments import add_experiment_commands

    parser = _Parser(
        prog="dqnlib",
        description="Train, evaluate and plot DQN-family agents on gymnasium environments.",
    )
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=_Parser
    )

    train = sub.add_parser(
        "train",
        help="train an agent and write CSV logs, a plot and the model to a run directory",
        description="Train an agent. Config = defaults < preset < --seed/--steps < --set.",
    )
    train.add_argument("env_id", nargs="?", help="a registered gymnasium id, e.g. CartPole-v1")
    train.add_argument(
        "--preset", help="preset name (`dqnlib presets ENV_ID` lists them) or a .json file"
    )
    train.add_argument("--config", help="rerun a saved RUN_DIR/config.json (with --set changes)")
    train.add_argument("--seed", type=int, help="seed of every random part (default 0)")
    train.add_argument("--steps", type=int, help="total env steps (train.total_steps)")
    train.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config field, e.g. --set agent.lr=5e-4 --set network.dueling=true "
        "--set agent.rule.args.target=dqn (VALUE is read as JSON; repeatable)",
    )
    train.add_argument(
        "--run-dir", help="output directory (default runs/<env>-<preset>-s<seed>-<time>)"
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.add_argument(
        "--resume",
        metavar="RUN_DIR",
        help="continue RUN_DIR from its newest intact checkpoint (with --steps: a new total)",
    )
    _add_imports(train)
    train.set_defaults(func=cmd_train)

    ev = sub.add_parser(
        "eval",
        help="evaluate a trained run's greedy policy",
        description="Run greedy episodes with RUN_DIR/model.pt and print the mean return.",
    )
    ev.add_argument("run_dir", help="a run directory written by `dqnlib train`")
    ev.add_argument("--episodes", type=_positive, default=20, help="episodes to play (default 20)")
    ev.add_argument("--seed", type=int, default=12345, help="seed of the first reset")
    _add_imports(ev)
    ev.set_defaults(func=cmd_eval)

    plot = sub.add_parser(
        "plot",
        help="plot score per episode (several runs: mean and spread)",
        description="Per-episode score and its moving average, with greedy evaluations marked. "
        "Several runs: their mean and min-max band by episode, cut to the shortest run; to "
        "compare seeds and conditions by env step with confidence intervals, use dqnlib compare.",
    )
    plot.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories")
    plot.add_argument("-o", "--output", default="episodes.png", help="PNG file to write")
    plot.add_argument(
        "--window", type=_positive, default=20, help="moving-average window (episodes)"
    )
    plot.add_argument("--title", help="figure title")
    plot.set_defaults(func=cmd_plot)

    add_experiment_commands(sub)

    presets = sub.add_parser(
        "presets", help="list presets for an env id", description="List or show presets."
    )
    presets.add_argument("env_id", nargs="?", default="CartPole-v1", help="environment id")
    presets.add_argument("--show", metavar="PRESET", help="print the resolved config of a preset")
    presets.set_defaults(func=cmd_presets)

    unlock = sub.add_parser(
        "unlock",
        help="remove a run directory's lock left by a process that cannot release it",
        description="Remove RUN_DIR/.lock. Refused while a live process holds it, unless --force "
        "(for a lock on a network filesystem whose holder is gone).",
    )
    unlock.add_argument("run_dir", help="the run directory")
    unlock.add_argument("--force", action="store_true", help="remove it even while held")
    unlock.set_defaults(func=cmd_unlock)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; user errors print one line and return exit code 2 (``DQNLIB_DEBUG=1``
    shows the traceback instead).

    Args:
        argv: The arguments after the program name; None: ``sys.argv[1:]``.

    Returns:
        The exit code (2 for a user error).
    """
    from dqnlib.run.checkpoint import CheckpointError

    args = build_parser().parse_args(argv)

    def one_line(message: Warning | str, *_: object, **__: object) -> None:
        print(f"dqnlib {args.command}: warning: {' '.join(str(message).split())}",
              file=sys.stderr)  # fmt: skip

    with warnings.catch_warnings():  # warnings as one line each, for this call only
        warnings.showwarning = one_line
        try:
            return int(args.func(args))
        except (CLIError, ValueError, OSError, CheckpointError) as err:
            if os.environ.get("DQNLIB_DEBUG"):
                raise
            message = " ".join(str(err).split()) or type(err).__name__
            print(f"dqnlib {args.command}: error: {message}", file=sys.stderr)
            return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
