r"""The Atari (ALE) pipeline: grayscale, crop the HUD, resize, frame skip and stack.

Training BeamRider for real (the thesis' game; preset ``dqnlib/presets/ALE_BeamRider-v5.json``:
Nature CNN, death partition, 500k-transition frame replay of ~3.6 GB)::

    pip install 'dqnlib[atari]'
    dqnlib train ALE/BeamRider-v5 --preset dueling-ddqn-death --steps 10000000 \
        --run-dir runs/beamrider --set device=cuda   # leave out device=cuda on a CPU
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import gymnasium as gym
from gymnasium.wrappers import AtariPreprocessing, FrameStackObservation, ResizeObservation

from dqnlib.wrappers.crop import CropObservation
from dqnlib.wrappers.extras import require_module
from dqnlib.wrappers.life_loss import LifeLossInfo
from dqnlib.wrappers.thesis_reward import ThesisReward

ALE_FRAME_HEIGHT = 210
ALE_FRAME_WIDTH = 160


@dataclass(frozen=True)
class Crop:
    """A region of a frame: rows ``top:top+height``, columns ``left:left+width``.

    Args:
        top: the first row kept.
        left: the first column kept.
        height: how many rows are kept.
        width: how many columns are kept.
    """

    top: int
    left: int
    height: int
    width: int


# Play-field regions that leave out each game's HUD (score, level, lives), on the 210x160 frame.
HUD_CROPS: Mapping[str, Crop] = MappingProxyType(
    {"BeamRider": Crop(top=42, left=0, height=138, width=160)}
)


def ale_game_name(env_id: str) -> str:
    """The game of an ALE id: ``"ALE/BeamRider-v5"`` -> ``"BeamRider"``."""
    return env_id.split("/")[-1].split("-")[0].removesuffix("NoFrameskip")


def make_atari_env(
    env_id: str,
    *,
    crop: Crop | Literal["hud"] | None = "hud",
    screen_size: int = 84,
    frame_stack: int = 4,
    frame_skip: int = 4,
    noop_max: int = 30,
    thesis_reward: bool = True,
    terminated_is_death: bool = False,
    **make_kwargs: Any,
) -> gym.Env:
    """Make an ALE env (e.g. ``"ALE/BeamRider-v5"``) with the thesis' preprocessing.

    Order: gymnasium's ``AtariPreprocessing`` (``noop_max`` no-op starts, ``frame_skip`` with
    max-pooling of the last two frames, grayscale) -> :class:`CropObservation` -> gymnasium's
    ``ResizeObservation`` to ``screen_size`` square -> ``FrameStackObservation(frame_stack)``,
    giving ``(frame_stack, screen_size, screen_size)`` uint8 observations. Then
    :class:`LifeLossInfo` (lives from ALE; with ``terminated_is_death`` a game over counts as a
    death too) and, with ``thesis_reward``, :class:`ThesisReward`.

    ``crop="hud"`` uses :data:`HUD_CROPS` for the game when listed, else the full frame;
    ``None`` never crops. ``make_kwargs`` go to ``gym.make`` (e.g. ``render_mode``,
    ``repeat_action_probability``). Needs the ``atari`` extra (ale-py and OpenCV).

    Args:
        env_id: an ALE id.
        crop: a ``Crop``, ``"hud"`` (the game's ``HUD_CROPS`` entry) or None (no crop).
        screen_size: the side of the square frames.
        frame_stack: how many frames an observation stacks.
        frame_skip: env frames per action.
        noop_max: the most no-op actions at an episode's start.
        thesis_reward: whether the reward becomes +1/-1/0 (``ThesisReward``).
        terminated_is_death: whether a game over counts as a lost life.
    """
    if frame_stack < 1:
        raise ValueError(f"frame_stack must be >= 1, got {frame_stack}")
    if screen_size < 1:
        raise ValueError(f"screen_size must be >= 1, got {screen_size}")
    gym.register_envs(require_module("ale_py", "atari", env_id))
    require_module("cv2", "atari", env_id)
    region = HUD_CROPS.get(ale_game_name(env_id)) if crop == "hud" else crop
    if region is not None and not isinstance(region, Crop):
        raise TypeError(f"crop must be a Crop, 'hud' or None, got {crop!r}")
    env: gym.Env = gym.make(env_id, frameskip=1, **make_kwargs)
    env = AtariPreprocessing(
        env,
        noop_max=noop_max,
        frame_skip=frame_skip,
        screen_size=(ALE_FRAME_WIDTH, ALE_FRAME_HEIGHT),
        grayscale_obs=True,
    )
    if region is not None:
        env = CropObservation(env, region.top, region.left, region.height, region.width)
    env = ResizeObservation(env, (screen_size, screen_size))
    env = FrameStackObservation(env, frame_stack)
    env = LifeLossInfo(env, terminated_is_death=terminated_is_death)
    return ThesisReward(env) if thesis_reward else env
