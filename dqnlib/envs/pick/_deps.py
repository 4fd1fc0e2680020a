"""Lazy access to the optional MuJoCo dependency."""

from __future__ import annotations

import os
import sys
from types import ModuleType

INSTALL_HINT = "the picking environment needs MuJoCo: pip install dqnlib[mujoco]"
GL_CHOICES = ("egl", "osmesa", "glfw")


def import_mujoco() -> ModuleType:
    """Import and return ``mujoco``, or raise ModuleNotFoundError with the install hint.

    On a headless Linux machine (no ``DISPLAY``) with ``MUJOCO_GL`` unset, ``MUJOCO_GL=egl``
    is chosen before MuJoCo is first imported, because MuJoCo reads it only at import.
    """
    if "mujoco" not in sys.modules and sys.platform.startswith("linux"):
        headless = not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")
        if headless and "MUJOCO_GL" not in os.environ:
            os.environ["MUJOCO_GL"] = "egl"
    try:
        import mujoco
    except ModuleNotFoundError as err:
        raise ModuleNotFoundError(INSTALL_HINT, name="mujoco") from err
    return mujoco


mujoco = import_mujoco()
