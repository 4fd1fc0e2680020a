"""Reading configs: type coercion naming the key, merging, ``key=value``, and the keys of
0.1.0 and 0.2.0 moved to their place now."""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import types
import typing
from typing import Any, Literal

from dqnlib.config.base import ConfigError, PartSpec


def _part_spec(value: Any, key: str) -> PartSpec:
    """A bare name, ``flag:NAME`` (the flag route's short form) or ``{"name", "args"}``."""
    if isinstance(value, PartSpec):
        return value
    if isinstance(value, str):
        if value.startswith("flag:"):
            return PartSpec("flag", {"name": value.removeprefix("flag:")})
        return PartSpec(value)
    if isinstance(value, dict) and set(value) <= {"name", "args"} and "name" in value:
        name, args = value["name"], value.get("args") or {}
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{key}.name must be a registered name, got {name!r}")
        if not isinstance(args, dict) or not all(isinstance(k, str) for k in args):
            raise ConfigError(f"{key}.args must be a mapping with string keys, got {args!r}")
        return PartSpec(name, dict(args))
    raise ConfigError(f'{key} must be a name or {{"name": ..., "args": {{...}}}}, got {value!r}')


def coerce(value: Any, hint: Any, key: str) -> Any:
    """Convert ``value`` to the type ``hint``, raising ``ConfigError`` naming ``key``.

    Args:
        value: The value read (from JSON or an override).
        hint: The field's type hint (unions, Literals, lists, tuples, dicts, dataclasses,
            ``PartSpec`` and scalars).
        key: The config key, for error messages.

    Returns:
        The converted value.

    Raises:
        ConfigError: If the value does not fit the hint.
    """
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return coerce(value, arg, key)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError("; or ".join(errors))
    if hint is PartSpec:
        return _part_spec(value, key)
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"{key} must be one of {list(args)}, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        item = args[0]
        if dataclasses.is_dataclass(item):
            items = [from_dict(item, v, f"{key}[{i}]") for i, v in enumerate(value)]
        else:
            items = [coerce(v, item, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise ConfigError(f"{key} must be a mapping with string keys, got {value!r}")
        return dict(value)
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, key)
    return _scalar(value, hint, key)


def _scalar(value: Any, hint: Any, key: str) -> Any:
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        return int(value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ConfigError(f"{key} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{key} must be a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        return value
    if hint is typing.Any:
        return value
    raise ConfigError(f"{key}: unsupported type {hint!r}")


def from_dict(cls: type, data: Any, prefix: str) -> Any:
    """Build dataclass ``cls`` from a mapping, every field coerced; unknown keys refused.

    Args:
        cls: The dataclass.
        data: A mapping of its fields (missing ones take their defaults).
        prefix: The section's key, for error messages ("" at the top).

    Returns:
        The instance.

    Raises:
        ConfigError: If ``data`` is not a mapping, a key is unknown, or a value is invalid.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or 'config'} must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown config key {where}{unknown[0]} (known: {sorted(names)})")
    kwargs = {
        name: coerce(value, hints[name], f"{prefix}.{name}" if prefix else name)
        for name, value in data.items()
    }
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as err:  # a part's own settings check
        raise ConfigError(f"{prefix or 'config'}: {err}") from None


def _is_spec(value: Any) -> bool:
    return isinstance(value, dict) and "name" in value and set(value) <= {"name", "args"}


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Recursively merge ``override`` into a copy of ``base`` (lists are replaced, not merged).

    A named part is replaced whole when the override names another part (its arguments do
    not carry over); a bare name in ``base`` takes an override of its ``args``.

    Args:
        base: The nested dict merged into (not changed).
        override: The nested dict whose values win.

    Returns:
        The merged dict.
    """
    out = dict(base)
    for key, value in override.items():
        current = out.get(key)
        if isinstance(current, str) and isinstance(value, dict) and set(value) <= {"args"}:
            current = {"name": current, "args": {}}
        if isinstance(value, dict) and isinstance(current, dict):
            named_other = _is_spec(value) and value.get("name") != current.get("name")
            out[key] = (
                value
                if named_other or (_is_spec(value) and not _is_spec(current))
                else merge(current, value)
            )
        else:
            out[key] = value
    return out


def parse_override(text: str) -> dict[str, Any]:
    """Turn ``a.b=value`` into ``{"a": {"b": value}}``; the value is read as JSON, else a string.
    A key of 0.2.0 that moved (``MOVED``) comes back at its new place.

    Args:
        text: ``dotted.key=value``.

    Returns:
        The nested dict.

    Raises:
        ConfigError: If ``text`` has no ``=`` or no key, or sets a record (``imports``,
            ``objects``: what was imported or given, not a setting).
    """
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise ConfigError(f"override must look like key=value, got {text!r}")
    if key.strip().split(".")[0] in RECORDS:
        raise ConfigError(
            f"{key.strip()} records what a run imported or was given, not a setting: give "
            "each module with --import (it is imported then, and recorded)"
        )
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    out: dict[str, Any] = {}
    node = out
    parts = key.strip().split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return move_keys(out)


RECORDS = ("imports", "objects")
"""Top-level config keys that record what happened (modules imported, parts given as
objects): never set by an override."""

_PER_KEYS = {"alpha": "alpha", "beta_start": "beta_start", "beta_end": "beta_end",
             "beta_steps": "beta_steps", "priority_eps": "eps"}  # fmt: skip

MOVED = {
    ("agent", "gamma"): ("returns", "gamma"),
    ("replay", "n_step"): ("returns", "n_step"),
    ("replay", "batch_size"): ("train", "batch_size"),
}
"""Keys of 0.1.0 and 0.2.0 (section, key) -> their place since 0.3.0: under the part that
reads them (the returns by the collector, the replay and the divergence guard; the batch size
by the update schedule)."""


def move_keys(data: dict[str, Any]) -> dict[str, Any]:
    """``MOVED``'s old keys put at their new place (a copy; other keys untouched).

    Args:
        data: A partial config as nested dicts.

    Returns:
        The rewritten copy.

    Raises:
        ConfigError: If a key is given at both places with different values.
    """
    out = dict(data)
    for (old_section, key), (section, new_key) in MOVED.items():
        old, new = out.get(old_section), out.get(section, {})
        if not isinstance(old, dict) or key not in old or not isinstance(new, dict):
            continue  # nothing to move, or not a mapping (from_dict names it)
        old, new = dict(old), dict(new)
        value = old.pop(key)
        if new_key in new and new[new_key] != value:
            raise ConfigError(
                f"{old_section}.{key} is {section}.{new_key} since 0.3.0: set one of them, "
                f"got {value!r} and {new[new_key]!r}"
            )
        new[new_key] = value
        out[old_section], out[section] = old, new
        if not old:
            del out[old_section]  # it held only moved keys
    return out


def migrate(data: dict[str, Any]) -> dict[str, Any]:
    """Rewrite keys of dqnlib 0.1.0 and 0.2.0 to their place now (a copy; other keys
    untouched): ``agent.target``/``agent.loss`` -> ``agent.rule.args``; ``replay.alpha``,
    ``beta_*`` and ``priority_eps`` -> ``replay.sampler.args`` (``eps``); ``MOVED``'s keys
    (``agent.gamma`` -> ``returns.gamma``, ...). A config of today comes back equal.

    Args:
        data: A partial config as nested dicts.

    Returns:
        The rewritten copy.

    Raises:
        ConfigError: If 0.1.0 PER keys come without a ``replay.sampler``, or a moved key is
            given at both places with different values.
    """
    out = move_keys(data)
    agent = out.get("agent")
    if isinstance(agent, dict) and ({"target", "loss"} & set(agent)):
        agent = dict(agent)
        moved = {k: agent.pop(k) for k in ("target", "loss") if k in agent}
        agent["rule"] = merge(agent.get("rule", {"name": "td", "args": {}}), {"args": moved})
        out["agent"] = agent
    replay = out.get("replay")
    if isinstance(replay, dict) and set(_PER_KEYS) & set(replay):
        replay = dict(replay)
        moved = {_PER_KEYS[k]: replay.pop(k) for k in list(replay) if k in _PER_KEYS}
        sampler = replay.get("sampler")
        if sampler is None:
            raise ConfigError(
                f"replay.{next(k for k in data['replay'] if k in _PER_KEYS)} is an "
                "argument of the prioritized sampler: set replay.sampler to "
                '{"name": "prioritized", "args": {...}}'
            )
        if sampler != "uniform":  # 0.1.0 kept these keys even for uniform sampling
            replay["sampler"] = merge({"name": sampler} if isinstance(sampler, str) else sampler,
                                      {"args": moved})  # fmt: skip
        out["replay"] = replay
    return out
