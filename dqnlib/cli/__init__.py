"""Command line: ``dqnlib train | eval | plot | presets | unlock | seeds | experiment | compare |
tune | offline | dataset`` (also ``python -m dqnlib``). One module a family of commands:
``train``, ``inspection`` (eval, plot, presets, unlock), ``experiments`` (seeds, experiment,
compare, tune), ``offline`` (offline, dataset); ``common`` holds what they share."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence

from dqnlib.cli.common import EXIT_USAGE, CLIError, Parser
from dqnlib.cli.experiments import add_experiment_commands
from dqnlib.cli.inspection import add_inspection_commands
from dqnlib.cli.offline import add_offline_commands
from dqnlib.cli.train import add_train_command

__all__ = ["CLIError", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (its help texts are the CLI reference)."""
    parser = Parser(
        prog="dqnlib",
        description="Train, evaluate and plot DQN-family agents on gymnasium environments.",
    )
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=Parser
    )
    add_train_command(sub)
    add_inspection_commands(sub)
    add_experiment_commands(sub)
    add_offline_commands(sub)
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
        print(f"dqnlib {args.command}: warning: {' '.join(str(message).split())}", file=sys.stderr)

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
