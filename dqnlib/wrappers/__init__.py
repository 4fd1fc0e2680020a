"""Gymnasium wrappers: pipeline builders for learning from pixels (MinAtar, Atari), action
masks from info, partial observations (``KeepObservation``, ``hide_velocities``)."""

from dqnlib.wrappers.action_mask import InfoActionMask, reports_info_mask
from dqnlib.wrappers.atari import HUD_CROPS, Crop, make_atari_env
from dqnlib.wrappers.crop import CropObservation
from dqnlib.wrappers.life_loss import LifeLossInfo
from dqnlib.wrappers.minatar import make_minatar_env
from dqnlib.wrappers.partial import VELOCITY_FREE, KeepObservation, hide_velocities
from dqnlib.wrappers.pipeline import make_pixel_env, pixel_extra
from dqnlib.wrappers.thesis_reward import ThesisReward

__all__ = [
    "HUD_CROPS",
    "VELOCITY_FREE",
    "Crop",
    "CropObservation",
    "InfoActionMask",
    "KeepObservation",
    "LifeLossInfo",
    "ThesisReward",
    "hide_velocities",
    "make_atari_env",
    "make_minatar_env",
    "make_pixel_env",
    "pixel_extra",
    "reports_info_mask",
]
