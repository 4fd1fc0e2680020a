"""Small geometric helpers shared by the parts."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def look_at_xyaxes(
    position: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)
) -> str:
    """Return an MJCF ``xyaxes`` string for a camera at ``position`` looking at ``target``.

    MuJoCo cameras look along their -z axis; ``up`` sets the image's upward direction.
    """
    z = np.asarray(position, float) - np.asarray(target, float)
    z /= np.linalg.norm(z)
    x = np.cross(np.asarray(up, float), z)
    norm = np.linalg.norm(x)
    if norm < 1e-9:
        raise ValueError("up must not be parallel to the viewing direction")
    x /= norm
    y = np.cross(z, x)
    return " ".join(f"{v:.6f}" for v in (*x, *y))


def yaw_quat(yaw: float) -> np.ndarray:
    """Return the unit quaternion (w, x, y, z) of a rotation by ``yaw`` about the world z axis."""
    return np.array([np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)])
