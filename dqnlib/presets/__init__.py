"""Presets: partial configs stored as JSON files in this package, one file per environment id."""

from __future__ import annotations

import json
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from dqnlib.config import Config, ConfigError, config_from_dict, merge, parse_override
from dqnlib.config.base import read_json_object
from dqnlib.config.parse import move_keys

GENERIC = "generic"


def _read(name: str) -> dict[str, Any] | None:
    path = resources.files(__name__) / f"{name.replace('/', '_')}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _env_file(env_id: str) -> dict[str, Any]:
    """The env's own preset file, else its namespace's (``MinAtar/Asterix-v1`` -> MinAtar)."""
    namespace = env_id.rpartition("/")[0]
    found = _read(env_id) or (_read(namespace) if namespace else None)
    return found or {}


def _load(name: str) -> dict[str, Any] | None:
    """The presets of a file by name, each with moved keys at their place now."""
    data = _read(name) if name == GENERIC else _env_file(name)
    if data is None:
        return None
    return {k: move_keys(v) for k, v in data.items() if not k.startswith("_")}


def default_preset(env_id: str) -> str | None:
    """The preset an env's file names as ``_default`` (used when no preset is given).

    Args:
        env_id: The environment id (its own file, else its namespace's).

    Returns:
        The name, or None.
    """
    return _env_file(env_id).get("_default")


def env_infos(env_id: str) -> set[str]:
    """The step-info flags ``env_id`` is known to report: ``life_lost`` for the pixel ids
    (``MinAtar/...``, ``ALE/...``: their pipeline adds it), none for the others.

    Args:
        env_id: The environment id.

    Returns:
        The flag names.
    """
    from dqnlib.wrappers.pipeline import pixel_extra

    return {"life_lost"} if pixel_extra(env_id) is not None else set()


def known_env(env_id: str) -> bool:
    """Whether ``env_id`` is an environment this process can name: registered with gymnasium
    (dqnlib's own and ``--import``-ed ones too), a pixel id, or one with a preset file.

    Args:
        env_id: The environment id.

    Returns:
        True if it is known.
    """
    import gymnasium as gym

    from dqnlib.wrappers.pipeline import pixel_extra

    return env_id in gym.registry or pixel_extra(env_id) is not None or bool(_env_file(env_id))


def available_presets(env_id: str) -> list[str]:
    """Preset names that fit ``env_id``: its own file's presets plus the generic ones, less
    the generic presets needing a step-info flag the env is not known to report (the death
    partition reads ``info["life_lost"]``; an env of yours that reports it can still name
    the preset).

    Args:
        env_id: The environment id.

    Returns:
        The names, sorted ("base" excluded).
    """
    own = _load(env_id) or {}
    needs = (_read(GENERIC) or {}).get("_needs_info", {})
    infos = env_infos(env_id)
    generic = {name for name in _load(GENERIC) or {} if set(needs.get(name, [])) <= infos}
    names = generic | set(own)
    names.discard("base")
    return sorted(names)


def preset_overrides(env_id: str, preset: str) -> dict[str, Any]:
    """The partial config of ``preset`` for ``env_id``: generic, then env base, then the
    generic preset's defining keys again (generic.json's ``_defining``: what makes the preset
    that algorithm, which a base must not undo), then env preset.

    Args:
        env_id: The environment id.
        preset: A preset name.

    Returns:
        The partial config.

    Raises:
        ConfigError: If ``preset`` is unknown for ``env_id``.
    """
    generic = _load(GENERIC) or {}
    own = _load(env_id) or {}
    if (preset not in generic and preset not in own) or preset == "base":
        raise ConfigError(
            f"unknown preset {preset!r} for {env_id}; "
            f"available: {', '.join(available_presets(env_id))}"
        )
    out = merge(generic.get(preset, {}), own.get("base", {}))
    defining = (_read(GENERIC) or {}).get("_defining", {}).get(preset, [])
    out = merge(out, _subset(generic.get(preset, {}), defining))
    return merge(out, own.get(preset, {}))


def _subset(partial: dict[str, Any], dotted_keys: Sequence[str]) -> dict[str, Any]:
    """The entries of ``partial`` at ``dotted_keys`` (``"returns.n_step"``), nested as in it."""
    out: dict[str, Any] = {}
    for dotted in dotted_keys:
        *sections, key = dotted.split(".")
        source, target = partial, out
        for section in sections:
            source = source.get(section, {})
            target = target.setdefault(section, {})
        if key in source:
            target[key] = source[key]
    return out


def preset_file(path: str | Path) -> dict[str, Any]:
    """A preset from a JSON file: one partial config (keys starting with ``_`` are notes; keys
    of 0.2.0 that moved come back at their place now).

    Args:
        path: The JSON file.

    Returns:
        The partial config.

    Raises:
        ConfigError: If the file is unreadable or not a JSON object.
    """
    data = read_json_object(Path(path), "preset file")
    return move_keys({k: v for k, v in data.items() if not k.startswith("_")})


def resolve_config(
    env_id: str,
    preset: str | None,
    *,
    seed: int | None = None,
    steps: int | None = None,
    overrides: Sequence[str] = (),
) -> Config:
    """Defaults, then the preset (a name, a ``.json`` file, or the env's default preset),
    then ``seed`` and ``steps``, then each ``key=value`` override.

    Args:
        env_id: The environment id.
        preset: A preset name, a path ending in ``.json``, or None for the env's default preset (no
            preset when it has none).
        seed: The run's seed; None: the preset's or the default (0).
        steps: ``train.total_steps``; None: the preset's or the default.
        overrides: ``key=value`` strings, applied in order.

    Returns:
        The validated config.

    Raises:
        ConfigError: If the preset is unknown or unreadable, a preset file names another
            env_id, or the result is invalid.
    """
    data: dict[str, Any] = {"env_id": env_id}
    preset = preset if preset is not None else default_preset(env_id)
    if preset is not None and preset.endswith(".json"):
        partial = preset_file(preset)
        if partial.get("env_id", env_id) != env_id:
            raise ConfigError(
                f"preset file {preset} sets env_id {partial['env_id']!r}, but the command "
                f"line names {env_id!r}: drop one of them"
            )
        data = merge(data, partial)
    elif preset is not None:
        data = merge(data, preset_overrides(env_id, preset))
    if seed is not None:
        data["seed"] = seed
    if steps is not None:
        data = merge(data, {"train": {"total_steps": steps}})
    for text in overrides:
        data = merge(data, parse_override(text))
    return config_from_dict(data)
