"""The camera part: offscreen renderers for the scene and wrist cameras, and preprocessing."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dqnlib.envs.pick._deps import GL_CHOICES, mujoco

CAMERAS = ("scene", "wrist", "cell")
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


@dataclass(frozen=True)
class ImageSpec:
    """How image observations are made.

    Attributes:
        cameras: which cameras to stack along the channel axis ("scene", "wrist", "cell"). The
            default, the wrist camera alone, shows the box large once the gripper is over it
            and costs half the renders of two cameras (one offscreen render per camera per
            step); the scene camera shows the whole arm but the box as a few pixels; the cell
            camera (``CELL_IMAGE``, ``observation="deployable"``) is fixed beside the table,
            framing the spawn area and the lift from every start.
        height, width: size of the observation.
        grayscale: one channel per camera when True, RGB (three, the default) when False. In
            grayscale a grasped orange box was grey 108 on a table at 92.
        render_height, render_width: size rendered before cropping and resizing
            (default: the observation size, which needs no resize at all).
        crop: (top, left, height, width) in rendered pixels, or None for the whole image.
    """

    cameras: tuple[str, ...] = ("wrist",)
    height: int = 84
    width: int = 84
    grayscale: bool = False
    render_height: int | None = None
    render_width: int | None = None
    crop: tuple[int, int, int, int] | None = None

    def __post_init__(self) -> None:
        if not self.cameras or any(c not in CAMERAS for c in self.cameras):
            raise ValueError(f"cameras must be a non-empty subset of {CAMERAS}, got {self.cameras}")
        for name in ("height", "width"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        rh, rw = self.render_size
        if rh < 1 or rw < 1:
            raise ValueError(f"render_height and render_width must be >= 1, got {(rh, rw)}")
        if self.crop is not None:
            top, left, h, w = self.crop
            if top < 0 or left < 0 or h < 1 or w < 1 or top + h > rh or left + w > rw:
                raise ValueError(f"crop {self.crop} does not fit the rendered size {(rh, rw)}")

    @property
    def render_size(self) -> tuple[int, int]:
        """(height, width) rendered before preprocessing."""
        return (self.render_height or self.height, self.render_width or self.width)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Observation shape (height, width, channels), channels last."""
        per_camera = 1 if self.grayscale else 3
        return (self.height, self.width, per_camera * len(self.cameras))


CELL_IMAGE = ImageSpec(cameras=("cell",))
"""The deployable observation's image: the fixed cell camera alone, 84x84 RGB."""


def make_renderer(model, height: int, width: int):
    """Create a ``mujoco.Renderer``, or raise RuntimeError naming MUJOCO_GL and its choices."""
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as err:  # the GL backends raise ImportError, RuntimeError, FatalError, ...
        backend = os.environ.get("MUJOCO_GL", "<unset>")
        raise RuntimeError(
            f"offscreen rendering failed with MUJOCO_GL={backend!r} ({type(err).__name__}: {err}). "
            f"Set the environment variable MUJOCO_GL to one of {', '.join(GL_CHOICES)} before "
            "importing mujoco (egl or osmesa render headless; osmesa needs libosmesa6)."
        ) from err


def resize_bilinear(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """Resize an (H, W, C) image with bilinear interpolation (pixel-centre aligned)."""
    h, w = image.shape[:2]
    if (h, w) == (height, width):
        return image
    ys = np.clip((np.arange(height) + 0.5) * h / height - 0.5, 0, h - 1)
    xs = np.clip((np.arange(width) + 0.5) * w / width - 0.5, 0, w - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    wy, wx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    img = image.astype(np.float32)
    top = img[y0][:, x0] * (1 - wx) + img[y0][:, x1] * wx
    bottom = img[y1][:, x0] * (1 - wx) + img[y1][:, x1] * wx
    out = top * (1 - wy) + bottom * wy
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def preprocess(
    image: np.ndarray,
    size: tuple[int, int],
    *,
    grayscale: bool,
    crop: Sequence[int] | None = None,
) -> np.ndarray:
    """Crop (top, left, height, width), resize to ``size`` and optionally gray an RGB image.

    Returns uint8 (height, width, 1) when ``grayscale`` else (height, width, 3).
    """
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3), got shape {image.shape}")
    if crop is not None:
        top, left, h, w = crop
        image = image[top : top + h, left : left + w]
    image = resize_bilinear(image, *size)
    if grayscale:
        gray = image.astype(np.float32) @ _LUMA
        image = np.clip(np.rint(gray), 0, 255).astype(np.uint8)[..., None]
    return image


class CameraRig:
    """Renders the configured cameras and stacks the preprocessed images (H, W, C) uint8."""

    def __init__(self, model, spec: ImageSpec | None = None) -> None:
        self.spec = spec or ImageSpec()
        self._renderer = make_renderer(model, *self.spec.render_size)
        self._out = np.zeros(self.spec.shape, dtype=np.uint8)

    def observe(self, data) -> np.ndarray:
        """Return a fresh observation array from the current simulation state."""
        s = self.spec
        per = 1 if s.grayscale else 3
        for i, camera in enumerate(s.cameras):
            self._renderer.update_scene(data, camera=camera)
            image = preprocess(
                self._renderer.render(), (s.height, s.width), grayscale=s.grayscale, crop=s.crop
            )
            self._out[..., i * per : (i + 1) * per] = image
        return self._out.copy()

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()
