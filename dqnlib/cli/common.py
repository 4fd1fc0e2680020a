"""What every command shares: exit codes, the one-line user error, ``--import`` handling and
the argument parser whose usage errors are one line."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from dqnlib.config import Config
from dqnlib.registry.imports import import_user_module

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


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit code 2), like every other."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_imports(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--import",
        dest="imports",
        action="append",
        metavar="MODULE",
        help="import MODULE (a dotted name, looked up from the working directory too, or a "
        ".py file) first, so that the envs and parts it registers can be named; repeatable",
    )
