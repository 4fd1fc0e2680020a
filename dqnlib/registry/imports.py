"""Importing the modules a user names with ``--import`` (a dotted name or a ``.py`` file)."""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from pathlib import Path


def import_user_module(name: str) -> None:
    """Import ``name``: a ``.py`` file (as a module named by its stem) or a dotted module name,
    looked up from the working directory too. Raises ``ImportError`` when it cannot."""
    if name.endswith(".py"):
        spec = importlib.util.spec_from_file_location(Path(name).stem, name)
        if spec is None or spec.loader is None or not Path(name).is_file():
            raise ImportError(f"no such file {name}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        return
    cwd = os.getcwd()
    sys.path.insert(0, cwd)
    try:
        importlib.import_module(name)
    finally:
        sys.path.remove(cwd)
