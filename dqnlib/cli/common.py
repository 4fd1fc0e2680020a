"""What every command shares: exit codes, the one-line user error, ``--import`` handling and
the argument parser whose usage errors are one line."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from dqnlib.registry.imports import (
    import_user_module,
    in_forms_given,
    missing_modules,
    module_name,
    recorded_form,
)

EXIT_USAGE = 2
EXIT_DIVERGED = 3


class CLIError(Exception):
    """A user error: printed as one line, exit code 2."""


def import_modules(forms: Sequence[str]) -> list[str]:
    """Import each ``--import`` module (a dotted name, found from the working directory too,
    or a ``.py`` file by any path) so that its envs and parts register.

    Args:
        forms: Dotted module names or ``.py`` paths.

    Returns:
        The forms as a run records them (a file by its absolute path).

    Raises:
        CLIError: If a module fails to import.
    """
    for form in forms:
        try:
            import_user_module(form)
        except ImportError as err:
            raise CLIError(f"--import {form}: {err}") from None
    return [recorded_form(form) for form in forms]


def require_imports(
    recorded: Sequence[str], given: Sequence[str], what: str, needed: Sequence[str] | None = None
) -> list[str]:
    """A run that used ``--import`` modules needs them again (by name, in any form); none is
    imported for it.

    Args:
        recorded: The modules the run recorded (``config.imports``).
        given: The modules imported now (any form).
        what: The run or file, for the message.
        needed: The recorded modules this command needs (``eval``: those of the env and the
            network); None: all of them.

    Returns:
        The recorded modules as the forms given now (for this process's children).

    Raises:
        CLIError: If a module the command needs is not imported, naming the forms that do.
    """
    missing = missing_modules(recorded if needed is None else needed, given)
    if missing:
        names = ", ".join(module_name(form) for form in missing)
        flags = " ".join(f"--import {form}" for form in missing)
        raise CLIError(
            f"{what} needs the module{'s' * (len(missing) > 1)} {names} it was trained with, "
            f"not imported now: pass {flags} (its dotted name, or any path to the same file)"
        )
    return in_forms_given(recorded, given)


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
