"""Crop a rectangular region of an image observation."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class CropObservation(gym.ObservationWrapper):
    """Keep rows ``top:top+height`` and columns ``left:left+width`` of each frame.

    Works on ``(H, W)`` and ``(H, W, C)`` Box observations; the crop applies to the first two
    axes and the dtype is kept. Used to cut the score/level HUD away before resizing.

    Args:
        env: the env whose frames are cropped.
        top: the first row kept.
        left: the first column kept.
        height: how many rows are kept.
        width: how many columns are kept.
    """

    def __init__(self, env: gym.Env, top: int, left: int, height: int, width: int) -> None:
        space = env.observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) not in (2, 3):
            raise TypeError(
                f"CropObservation needs a 2-D or 3-D Box observation space, got {space}"
            )
        for name, value in (("top", top), ("left", left)):
            if not isinstance(value, (int, np.integer)) or value < 0:
                raise ValueError(f"{name} must be a non-negative int, got {value!r}")
        for name, value in (("height", height), ("width", width)):
            if not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        frame_h, frame_w = space.shape[:2]
        if top + height > frame_h:
            raise ValueError(
                f"crop rows top={top} + height={height} = {top + height} exceed the frame "
                f"height {frame_h} (frame shape {space.shape})"
            )
        if left + width > frame_w:
            raise ValueError(
                f"crop columns left={left} + width={width} = {left + width} exceed the frame "
                f"width {frame_w} (frame shape {space.shape})"
            )
        super().__init__(env)
        self.rows = slice(int(top), int(top + height))
        self.cols = slice(int(left), int(left + width))
        self.observation_space = spaces.Box(
            low=space.low[self.rows, self.cols],
            high=space.high[self.rows, self.cols],
            dtype=space.dtype,
        )

    def observation(self, observation: Any) -> np.ndarray:
        """Return the cropped frame (a contiguous copy, so it does not pin the full frame).

        Args:
            observation: the env's frame.
        """
        return np.ascontiguousarray(observation[self.rows, self.cols])
