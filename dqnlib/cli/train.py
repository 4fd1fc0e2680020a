"""``dqnlib train``: start a run (an env id and preset, or ``--config``) or ``--resume`` one."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dqnlib.cli.common import EXIT_DIVERGED, CLIError, add_imports, import_modules, require_imports
from dqnlib.config import Config
from dqnlib.presets import resolve_config
from dqnlib.run.signals import Interrupted, StopSignals

if TYPE_CHECKING:
    from dqnlib.training.trainer import Trainer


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
        config.imports = require_imports(config.imports, imports, str(path))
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

    Ctrl-C (SIGINT) or SIGTERM ends the run at the end of its current step: its logs flushed,
    a checkpoint written there (when the run keeps checkpoints), its processes stopped, and
    one line on stderr saying how to go on; a second signal stops it where it is.

    Args:
        args: The parsed command line.

    Returns:
        The exit code: 0, ``EXIT_DIVERGED`` (3) when the divergence guard stopped the run,
        2 (and one line on stderr) when every actor of a distributed run died (the run
        saved as a stop, for ``--resume``), or 128 + the signal's number when a signal did
        (130 for SIGINT, 143 for SIGTERM).

    Raises:
        CLIError: On conflicting or missing arguments, a missing ``--import``, or a run directory
            that is a file.
    """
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
        require_imports(load_config(run_dir).imports, imports, str(run_dir))
    else:
        config = _new_config(args, imports)
        run_dir = Path(args.run_dir) if args.run_dir else _default_run_dir(config, args.preset)
    return start_run(args, run_dir, config, progress)


def start_run(
    args: argparse.Namespace, run_dir: Path, config: Config | None, progress: bool | None
) -> int:
    """Start ``config`` in ``run_dir`` (None: resume it) under the run's lock and the stop
    signals, as ``cmd_train`` says (``dqnlib offline`` starts its runs here too).

    Args:
        args: The parsed command line (``preset``, ``resume``, ``steps``).
        run_dir: The run directory.
        config: The run's config; None: resume ``run_dir``.
        progress: Whether to show a progress bar; None: when stderr is a terminal.

    Returns:
        The exit code, as ``cmd_train``'s.

    Raises:
        CLIError: If ``run_dir`` is a file.
    """
    if run_dir.exists() and not run_dir.is_dir():
        raise CLIError(f"--run-dir {run_dir} is a file, not a directory")
    from dqnlib.run.lock import RunLock

    created = not run_dir.exists()
    try:
        with StopSignals() as stops, RunLock(run_dir, command=" ".join(sys.argv)):
            return _start(args, run_dir, config, progress, stops)
    except Interrupted as stop:  # while the run started: nothing new to save
        then = (f"dqnlib train --resume {run_dir} continues from its last checkpoint"
                if args.resume else "nothing was trained")  # fmt: skip
        print(f"interrupted ({stop.name}) while the run started: {then}", file=sys.stderr)
        return stop.exit_code
    finally:
        if created and run_dir.is_dir() and not any(run_dir.iterdir()):
            run_dir.rmdir()  # a start that failed leaves no empty directory behind


def _start(
    args: argparse.Namespace,
    run_dir: Path,
    config: Config | None,
    progress: bool | None,
    stops: StopSignals,
) -> int:
    """Resume ``run_dir`` (``config`` None) or start ``config`` in it, then train; a signal
    while it trains ends it as ``cmd_train`` says."""
    from dqnlib import build_trainer
    from dqnlib.run.resume import resume_trainer

    if config is None:
        trainer, step = resume_trainer(run_dir, total_steps=args.steps, progress=progress)
    else:
        trainer = build_trainer(config, run_dir, progress=progress)
    try:
        if config is None:
            print(f"resuming {run_dir} from its checkpoint at env step {step}")
        elif config.offline.dataset is not None:
            print(
                f"training on dataset {config.offline.dataset} ({args.preset} preset, seed "
                f"{config.seed}) for {config.train.total_steps} gradient steps, evaluated on "
                f"{config.env_id} -> {run_dir}"
            )
        else:
            print(
                f"training {config.env_id} ({args.preset or 'default'} preset, seed "
                f"{config.seed}) for {config.train.total_steps} steps -> {run_dir}"
            )
        stops.defer(trainer.interrupt)
        try:
            return _train(trainer)
        finally:
            stops.ignore()  # what follows (a checkpoint, stopping Ray) runs to its end
    except Interrupted as stop:
        print(_stopped(trainer, stop, run_dir), file=sys.stderr)
        return stop.exit_code
    finally:
        trainer.close()  # its envs, and a distributed run's processes


def _train(trainer: Trainer) -> int:
    """Run the trainer (its run writes model.pt, the plot and summary.json) and print the
    summary; ``EXIT_DIVERGED`` when the divergence guard stopped it."""
    from dqnlib.run.outputs import summary_lines

    state = trainer.run()
    for line in summary_lines(trainer.outputs):
        print(line)
    if state.source_failed:
        print(f"dqnlib train: error: {state.stop_reason}", file=sys.stderr)
        return 2
    return EXIT_DIVERGED if state.diverged else 0


def _stopped(trainer: Trainer, stop: Interrupted, run_dir: Path) -> str:
    """After a signal: a checkpoint where the loop stopped (``stop.step``; none where the
    signal landed elsewhere), by the rule of the run's end; the line saying how to go on."""
    from dqnlib.training.checkpoints import CheckpointCallback

    head = f"interrupted ({stop.name}) at env step {trainer.state.step}"
    saving = [c for c in trainer.callbacks if isinstance(c, CheckpointCallback)]
    if not saving:
        return f"{head}: the run keeps no checkpoints (checkpoint.every_steps 0), nothing to resume"
    checkpoints = saving[0].manager
    before, failed = checkpoints.steps(), ""
    if stop.step is not None:
        try:
            saving[0].on_training_end(trainer)
        except Exception as err:  # any (a full disk, Ray killed apart): one line, not a traceback
            failed = f"; no checkpoint could be written now ({' '.join(str(err).split())[:200]})"
    after = checkpoints.steps()
    if not after:
        return f"{head}{failed}: no checkpoint yet, nothing to resume"
    written = " (checkpoint written)" if after[-1] not in before else ""
    return f"{head}{written}{failed}: dqnlib train --resume {run_dir} continues the run"


def add_train_command(sub: Any) -> None:
    """Add ``train`` to the CLI's subcommands.

    Args:
        sub: The subparsers of the ``dqnlib`` parser.
    """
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
    add_imports(train)
    train.set_defaults(func=cmd_train)
