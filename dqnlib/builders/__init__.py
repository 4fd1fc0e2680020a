"""Assembling parts from a ``Config``: every part by name or as an object.

A part given to ``build_agent`` as an object (or a factory) reaches the same place as one
named in the config; the optimizer is built after the network. The config records what was
used: registered names with their args, and parts given only as objects by their import path
(``config.objects``), which the config cannot rebuild. ``dqnlib.build_trainer`` (in
``dqnlib.launch``) puts the parts together into a trainer.
"""

from typing import Any

from dqnlib._moved import moved_name
from dqnlib.builders.agent import build_actor, build_agent
from dqnlib.builders.named import OBJECT, build_named, record_part
from dqnlib.builders.parts import (
    TORCH_SEED_OFFSET,
    build_exploration,
    build_network,
    build_schedule,
    build_update_rule,
)
from dqnlib.builders.replay import build_replay, build_router, flag_infos
from dqnlib.builders.running import apply_cpu_settings, build_collector, default_callbacks
from dqnlib.envs.make import EnvError, check_spaces, make_env, make_vec_env

__all__ = [
    "OBJECT",
    "TORCH_SEED_OFFSET",
    "EnvError",
    "apply_cpu_settings",
    "build_actor",
    "build_agent",
    "build_collector",
    "build_exploration",
    "build_named",
    "build_network",
    "build_replay",
    "build_router",
    "build_schedule",
    "build_update_rule",
    "check_spaces",
    "default_callbacks",
    "flag_infos",
    "make_env",
    "make_vec_env",
    "record_part",
]


def __getattr__(name: str) -> Any:
    """``build_trainer`` and ``build_learner``, which lived here in 0.2 (now
    ``dqnlib.build_trainer`` and ``build_schedule``)."""
    return moved_name(__name__, name)
