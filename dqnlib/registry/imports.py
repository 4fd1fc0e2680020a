"""The modules a user names with ``--import``: a dotted name, or a ``.py`` file by a relative or
absolute path. Whatever the form, a module is known by its name (a file's is its stem), so a
run trained with ``--import rules`` is satisfied by ``--import /elsewhere/rules.py`` from any
directory; a run records each module as it can be imported again from anywhere (a file by its
absolute path)."""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from collections.abc import Sequence
from pathlib import Path


def module_name(form: str) -> str:
    """The name a module is imported as: a ``.py`` file's stem, else the dotted name itself.

    Args:
        form: A dotted module name or a ``.py`` path.
    """
    return Path(form).stem if form.endswith(".py") else form


def recorded_form(form: str) -> str:
    """How a run records a module it imported: a ``.py`` file by its absolute path (importable
    from any directory), a dotted name as it is.

    Args:
        form: A dotted module name or a ``.py`` path.
    """
    return str(Path(form).resolve()) if form.endswith(".py") else form


def import_user_module(form: str) -> str:
    """Import ``form``: a ``.py`` file (as a module named by its stem) or a dotted module name,
    looked up from the working directory too.

    Args:
        form: A dotted module name or a ``.py`` path.

    Returns:
        The module's name.

    Raises:
        ImportError: If it cannot be imported.
    """
    if form.endswith(".py"):
        spec = importlib.util.spec_from_file_location(module_name(form), form)
        if spec is None or spec.loader is None or not Path(form).is_file():
            raise ImportError(f"no such file {form}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        return spec.name
    cwd = os.getcwd()
    sys.path.insert(0, cwd)
    try:
        importlib.import_module(form)
    finally:
        sys.path.remove(cwd)
    return form


def missing_modules(recorded: Sequence[str], given: Sequence[str]) -> list[str]:
    """The recorded modules that none of the given forms imports (matched by module name).

    Args:
        recorded: The modules a run recorded (any form).
        given: The modules imported now (any form).

    Returns:
        The recorded forms missing, in their order.
    """
    names = {module_name(form) for form in given}
    return [form for form in recorded if module_name(form) not in names]


def in_forms_given(recorded: Sequence[str], given: Sequence[str]) -> list[str]:
    """The recorded modules as the forms given now (the ones this process imported, which its
    children can import too), each recorded module matched by name; unmatched ones as recorded.

    Args:
        recorded: The modules a run recorded.
        given: The modules imported now.
    """
    by_name = {module_name(form): form for form in given}
    return [by_name.get(module_name(form), form) for form in recorded]
