"""Save a sequence of RGB frames as a GIF or MP4 through imageio (the ``mujoco`` extra)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def save_episode_video(
    frames: Sequence[np.ndarray], path: str | Path, *, fps: float = 25.0
) -> Path:
    """Write ``frames`` (each (H, W, 3) uint8) to ``path``; the suffix picks GIF or MP4.

    GIFs loop forever. MP4 needs the ``imageio-ffmpeg`` plugin. Returns the path written.

    Args:
        frames: the episode's frames, in order.
        path: the file to write (``.gif`` or ``.mp4``).
        fps: frames per second.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"path must end in .gif or .mp4, got {str(path)!r}")
    if len(frames) == 0:
        raise ValueError("frames must not be empty")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    stack = np.stack([np.asarray(f) for f in frames])
    if stack.dtype != np.uint8 or stack.ndim != 4 or stack.shape[-1] != 3:
        raise ValueError(f"frames must be (H, W, 3) uint8 images, got {stack.shape} {stack.dtype}")
    try:
        import imageio.v3 as iio
    except ModuleNotFoundError as err:
        raise ModuleNotFoundError(
            "saving videos needs imageio: pip install dqnlib[mujoco]", name="imageio"
        ) from err
    if suffix == ".gif":
        iio.imwrite(path, stack, duration=1000.0 / fps, loop=0)
    else:
        iio.imwrite(path, stack, fps=fps, codec="libx264")
    return path
