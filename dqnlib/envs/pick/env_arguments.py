"""``PickEnv``'s constructor arguments checked, each bad one refused with a one-line error."""

from __future__ import annotations

from typing import Any

import numpy as np

from dqnlib.envs.pick.limits import MotionLimits
from dqnlib.envs.pick.observation import OBSERVATIONS
from dqnlib.envs.pick.scene import MAX_RENDER_SIZE


def check_arguments(
    observation: str,
    render_mode: str | None,
    step_size: float,
    yaw_step: float,
    yaw_limit: float,
    max_episode_steps: int,
    render_size: tuple[int, int],
    workspace: Any,
    limits: MotionLimits,
) -> tuple[np.ndarray, np.ndarray]:
    """Check ``PickEnv``'s arguments against each other and the motion limits.

    Args:
        observation: The observation mode (one of ``OBSERVATIONS``).
        render_mode: None or "rgb_array".
        step_size: A move action's displacement (m), at most ``limits.max_displacement``.
        yaw_step: A turn action's angle (rad), at most ``limits.max_turn``.
        yaw_limit: The largest tool yaw either way (rad).
        max_episode_steps: The episode's length in env steps.
        render_size: The rendered frame's (height, width).
        workspace: ((x, y, z) low, (x, y, z) high) of the tool's box (m).
        limits: The command layer's limits.

    Returns:
        The workspace's low and high corners as arrays.

    Raises:
        ValueError: Naming the first bad argument.
    """
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
    if not step_size > 0:
        raise ValueError(f"step_size must be > 0, got {step_size}")
    if not yaw_step > 0 or not yaw_limit >= 0:
        raise ValueError(f"yaw_step must be > 0 and yaw_limit >= 0, got {yaw_step}, {yaw_limit}")
    if max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
    max_h, max_w = MAX_RENDER_SIZE
    if not (1 <= render_size[0] <= max_h and 1 <= render_size[1] <= max_w):
        raise ValueError(f"render_size must be within (1, 1)..{MAX_RENDER_SIZE}, got {render_size}")
    low, high = np.asarray(workspace[0], float), np.asarray(workspace[1], float)
    if low.shape != (3,) or high.shape != (3,) or not np.all(low < high):
        raise ValueError(f"workspace must be ((x, y, z) low, (x, y, z) high), got {workspace}")
    if step_size > limits.max_displacement:
        raise ValueError(
            f"step_size {step_size} m is above max_displacement {limits.max_displacement} m"
        )
    if yaw_step > limits.max_turn:
        raise ValueError(f"yaw_step {yaw_step} rad is above max_turn {limits.max_turn} rad")
    return low, high
