"""What a picking policy depends on, described as plain data, and how two descriptions differ.

``describe(env)`` gives a ``PickEnv``'s observation mode and layout, actions, control period
and timestep, arm and gripper, physics, motion limits, task (rewards, start modes), objects and
randomisation, as JSON values. ``mismatches(trained, actual)`` names, one reason each, what a
policy trained under ``trained`` cannot be trusted with in ``actual``: anything different, but
objects and randomisation only where ``actual`` leaves the training ranges (a range inside the
trained one, or no randomisation at all, is accepted). A robot bridge declares the same
description for its cell (``RobotBridge.description``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

SECTIONS = ("observation", "actions", "control", "robot", "physics", "motion", "task")
"""Sections that must match exactly (floats to a relative 1e-9)."""


def _plain(value: Any) -> Any:
    """Tuples as lists, numpy scalars as floats, dataclasses as dicts: JSON values."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        return value.item()
    return value


def describe(env: Any) -> dict[str, Any]:
    """Everything a policy for ``env`` depends on (``gym.make`` wrappers are looked through).

    Args:
        env: A ``PickEnv``, or an env wrapping one.

    Returns:
        The description, JSON values by section.

    Raises:
        ValueError: If ``env`` is no picking env.
    """
    from dqnlib.envs.pick.commands import ACTION_NAMES
    from dqnlib.envs.pick.env import OBS_LAYOUT, PickEnv
    from dqnlib.envs.pick.observation import PROPRIO_FIELDS_OF

    pick = getattr(env, "unwrapped", env)
    if not isinstance(pick, PickEnv):
        raise ValueError(f"a picking policy needs a PickEnv, got {type(pick).__name__}")
    kind = pick.observation_kind
    observation: dict[str, Any] = {"kind": kind}
    if kind == "vector":
        observation["layout"] = {k: [v.start, v.stop] for k, v in OBS_LAYOUT.items()}
    else:
        observation["image"] = _plain(pick.image_spec)
    if kind in PROPRIO_FIELDS_OF:
        observation["proprio"] = list(PROPRIO_FIELDS_OF[kind])
    physics = pick.physics
    limits = pick.command_limits
    return {
        "observation": observation,
        "actions": list(ACTION_NAMES),
        "control": {
            "control_period": physics.timestep * physics.substeps,
            "step_size": limits.step_size,
            "yaw_step": limits.yaw_step,
            "yaw_limit": limits.yaw_limit,
            "workspace": [_plain(limits.low), _plain(limits.high)],
            "max_episode_steps": pick.max_episode_steps,
        },
        "robot": _plain(pick.robot_spec),
        "physics": _plain(physics),
        "motion": _plain(pick.motion_limits),
        "task": _plain(pick.task.spec),
        "objects": _plain(pick.objects.spec),
        "randomisation": _plain(pick.randomiser.spec),
    }


def same_value(a: Any, b: Any) -> bool:
    """Equal as JSON values, floats to a relative 1e-9 (tuples and lists alike).

    Args:
        a: A value.
        b: Another.

    Returns:
        Whether they are the same.
    """
    if isinstance(a, float) or isinstance(b, float):
        both = isinstance(a, (int, float)) and isinstance(b, (int, float))
        return both and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_value(a[k], b[k]) for k in a)
    return a == b


def _differences(prefix: str, trained: Any, actual: Any) -> list[str]:
    if isinstance(trained, dict) and isinstance(actual, dict):
        out = []
        for key in sorted(set(trained) | set(actual)):
            out += _differences(f"{prefix}.{key}", trained.get(key), actual.get(key))
        return out
    if same_value(trained, actual):
        return []
    return [f"{prefix} (trained {trained!r}, here {actual!r})"]


def _modes(weights: dict[str, float] | None) -> set[str]:
    """The start modes drawn (None: every one)."""
    from dqnlib.envs.pick.task import START_MODES

    return set(START_MODES) if weights is None else {m for m, w in weights.items() if w > 0}


def _span(nominal: float, spread: list[float] | None) -> list[float]:
    return [nominal, nominal] if spread is None else list(spread)


def _inside(inner: list[float], outer: list[float]) -> bool:
    return outer[0] - 1e-12 <= inner[0] and inner[1] <= outer[1] + 1e-12


def _object_differences(trained: dict[str, Any], actual: dict[str, Any]) -> list[str]:
    out = []
    extra = sorted(set(actual["shapes"]) - set(trained["shapes"]))
    if extra:
        out.append(f"objects.shapes ({extra} were never trained on: {trained['shapes']})")
    for name in ("half_size", "mass", "friction"):
        here = _span(actual[name], actual[f"{name}_range"])
        then = _span(trained[name], trained[f"{name}_range"])
        if not _inside(here, then):
            out.append(f"objects.{name} ({here} here, outside the trained {then})")
    for name in ("x_range", "y_range", "yaw_range"):
        if not _inside(actual[name], trained[name]):
            out.append(f"objects.{name} ({actual[name]} here, outside the trained {trained[name]})")
    out += _differences("objects.length_ratio", trained["length_ratio"], actual["length_ratio"])
    return out


def _randomisation_differences(trained: dict[str, Any], actual: dict[str, Any]) -> list[str]:
    out = []
    for name, here in actual.items():
        then = trained.get(name)
        if isinstance(here, bool):
            ok = not here or bool(then)
        elif isinstance(here, list) or here is None or isinstance(then, list):
            ok = here is None or (then is not None and _inside(here, then))
        else:
            ok = here <= (then or 0) + 1e-12
        if not ok:
            out.append(f"randomisation.{name} ({here!r} here, beyond the trained {then!r})")
    return out


def mismatches(trained: dict[str, Any], actual: dict[str, Any]) -> list[str]:
    """What in ``actual`` a policy trained under ``trained`` was not trained for.

    Args:
        trained: The description the policy was trained under (its card's).
        actual: The description of the env or cell it is to act in.

    Returns:
        One reason per mismatch, naming the setting (empty: it may act there).
    """
    out = []
    for section in SECTIONS:
        then, here = trained.get(section), actual.get(section)
        if section == "task":  # a policy for every start mode may be given only some
            then, here = dict(then), dict(here)
            trained_modes, modes = (
                _modes(then.pop("start_weights")),
                _modes(here.pop("start_weights")),
            )
            if not modes <= trained_modes:
                out.append(
                    f"task.start_weights (modes {sorted(modes - trained_modes)} never trained)"
                )
        out += _differences(section, then, here)
    out += _object_differences(trained["objects"], actual["objects"])
    out += _randomisation_differences(trained["randomisation"], actual["randomisation"])
    return out
