"""The presets of offline runs (``offline.json``): one base every offline run keeps, and one
partial config per method, for any dataset."""

from __future__ import annotations

import json
from collections.abc import Sequence
from importlib import resources
from typing import Any

from dqnlib.config import Config, ConfigError, config_from_dict, merge, parse_override


def _presets() -> dict[str, Any]:
    return json.loads((resources.files("dqnlib.presets") / "offline.json").read_text())


def offline_presets() -> list[str]:
    """The offline presets' names, sorted.

    Returns:
        The names (``cql``, ``bc``, ...).
    """
    return sorted(k for k in _presets() if not k.startswith("_"))


def resolve_offline_config(
    dataset: str,
    env_id: str,
    preset: str,
    *,
    seed: int | None = None,
    steps: int | None = None,
    overrides: Sequence[str] = (),
) -> Config:
    """Defaults, then the offline base and ``preset``, then ``seed`` and ``steps`` (gradient
    steps), then each ``key=value`` override; ``offline.dataset`` is ``dataset``. An online
    preset (``offline-to-online``) is the env's default preset instead (``steps`` in env
    steps) with ``dataset`` as the preset's partition.

    Args:
        dataset: The dataset's id or path.
        env_id: The env evaluation plays (the dataset's).
        preset: An offline preset's name.
        seed: The run's seed; None: the default (0).
        steps: ``train.total_steps`` in gradient steps (env steps for an online preset);
            None: the base's (20,000; an online preset: the env preset's).
        overrides: ``key=value`` strings, applied in order.

    Returns:
        The validated config.

    Raises:
        ConfigError: If the preset is unknown or the result is invalid (an env-only key set).
    """
    presets = _presets()
    if preset not in offline_presets():
        raise ConfigError(
            f"unknown offline preset {preset!r}; available: {', '.join(offline_presets())}"
        )
    if presets[preset].get("_online"):
        return _online_with_dataset(dataset, env_id, presets[preset], seed, steps, overrides)
    data = merge({"env_id": env_id, "offline": {"dataset": dataset}}, presets["_base"])
    data = merge(data, presets[preset])
    if seed is not None:
        data["seed"] = seed
    if steps is not None:
        data = merge(data, {"train": {"total_steps": steps}})
    for text in overrides:
        data = merge(data, parse_override(text))
    return config_from_dict(data)


def _online_with_dataset(
    dataset: str,
    env_id: str,
    partial: dict[str, Any],
    seed: int | None,
    steps: int | None,
    overrides: Sequence[str],
) -> Config:
    """``env_id``'s default preset (with ``seed``, ``steps``) and ``partial`` over it, its
    partitions given ``dataset``, then the overrides."""
    from dqnlib.presets import resolve_config

    data = resolve_config(env_id, None, seed=seed, steps=steps).to_dict()
    extra = {k: v for k, v in partial.items() if not k.startswith("_")}
    extra["replay"] = dict(extra["replay"])
    extra["replay"]["partitions"] = [
        {**p, "dataset": dataset} for p in extra["replay"]["partitions"]
    ]
    data = merge(data, extra)
    for text in overrides:
        data = merge(data, parse_override(text))
    return config_from_dict(data)
