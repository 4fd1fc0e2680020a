"""Presets: partial configs stored as JSON files in this package, one file per environment id."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

from dqnlib.config import ConfigError, merge

GENERIC = "generic"


def _load(name: str) -> dict[str, Any] | None:
    path = resources.files(__name__) / f"{name.replace('/', '_')}.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    return {k: v for k, v in data.items() if not k.startswith("_")}


def default_preset(env_id: str) -> str | None:
    """The preset an env's file names as ``_default`` (used when no preset is given)."""
    path = resources.files(__name__) / f"{env_id.replace('/', '_')}.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text()).get("_default")


def available_presets(env_id: str) -> list[str]:
    """Preset names usable with ``env_id``: its own file's presets plus the generic ones."""
    own = _load(env_id) or {}
    names = set(_load(GENERIC) or {}) | set(own)
    names.discard("base")
    return sorted(names)


def preset_overrides(env_id: str, preset: str) -> dict[str, Any]:
    """The partial config of ``preset`` for ``env_id``: generic, then env base, then env preset."""
    generic = _load(GENERIC) or {}
    own = _load(env_id) or {}
    if (preset not in generic and preset not in own) or preset == "base":
        raise ConfigError(
            f"unknown preset {preset!r} for {env_id}; "
            f"available: {', '.join(available_presets(env_id))}"
        )
    out = merge(generic.get(preset, {}), own.get("base", {}))
    return merge(out, own.get(preset, {}))
