"""Import the optional packages behind the pixel games, or say which extra installs them."""

from __future__ import annotations

import importlib
from types import ModuleType


def require_module(module: str, extra: str, env_id: str) -> ModuleType:
    """Import ``module``, or raise ImportError telling which dqnlib extra provides it."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(
            f"env {env_id!r} needs the optional package {module!r}: install the "
            f"{extra!r} extra, e.g. pip install 'dqnlib[{extra}]'"
        ) from error
