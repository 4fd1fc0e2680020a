"""The configuration reference's parameter tables, rendered from the field declarations at build
time (``docs/hooks.py``): for each section of ``Config`` a row per key with its type, default,
constraint and doc (``dqnlib.config.fields``), so no table is kept by hand.

``render()`` gives every section; ``render("distributed")`` one.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from typing import Any, Literal

import dqnlib  # noqa: F401  (registers the built-in parts the constraints name)
from dqnlib.config import Config, PartitionConfig, PartSpec
from dqnlib.config.fields import constraints, field_docs

HEADER = "| key | type | default | allowed | what |\n|---|---|---|---|---|"


def _type(hint: Any) -> str:
    """A hint in a reader's words (``null`` for None, ``a | b`` for unions)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " \\| ".join(_type(a) for a in args)
    if origin is Literal:
        return " \\| ".join(f"`{json.dumps(a)}`" for a in args)
    if origin in (list, tuple):
        return f"list of {_type(args[0])}"
    if origin is dict:
        return "mapping"
    if hint is type(None):
        return "null"
    if hint is PartSpec:
        return "named part"
    if dataclasses.is_dataclass(hint):
        return "section"
    return getattr(hint, "__name__", str(hint))


def _default(field: dataclasses.Field) -> str:
    if field.default_factory is not dataclasses.MISSING:
        value = field.default_factory()
    else:
        value = field.default
    if isinstance(value, PartSpec):
        value = value.to_json()
    elif dataclasses.is_dataclass(value):
        return "(section)"
    return f"`{json.dumps(value)}`"


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _section_of(hint: Any) -> type | None:
    """The section's dataclass a field holds (``network``: settings or a named part), else None."""
    union = typing.get_origin(hint) in (typing.Union, types.UnionType)
    members = typing.get_args(hint) if union else (hint,)
    found = [m for m in members if dataclasses.is_dataclass(m) and m is not PartSpec]
    return found[0] if found else None


def table(cls: type, prefix: str) -> str:
    """One section's table: a row per field, ``prefix.field`` as its key.

    Args:
        cls: The section's dataclass.
        prefix: The section's key ("" for the top level).

    Returns:
        The markdown table.
    """
    hints, docs, rules = typing.get_type_hints(cls), field_docs(cls), constraints(cls)
    rows = [HEADER]
    for field in dataclasses.fields(cls):
        hint = hints[field.name]
        if _section_of(hint) is not None:
            continue  # a section of its own
        allowed = ", ".join(str(rule) for rule in rules[field.name]) or ""
        key = f"{prefix}.{field.name}" if prefix else field.name
        rows.append(
            f"| `{key}` | {_type(hint)} | {_default(field)} | {_cell(allowed)} "
            f"| {_cell(docs[field.name])} |"
        )
    return "\n".join(rows)


def sections() -> dict[str, type]:
    """Each section's key and dataclass, in ``Config``'s order ("" is the top level)."""
    out: dict[str, type] = {"": Config}
    hints = typing.get_type_hints(Config)
    for field in dataclasses.fields(Config):
        section = _section_of(hints[field.name])
        if section is not None:
            out[field.name] = section
        if field.name == "replay":
            out["replay.partitions[i]"] = PartitionConfig
    return out


def render(only: str | None = None) -> str:
    """The tables of every section (``only``: of that one, without its heading).

    Args:
        only: A section's key, or None for all.

    Returns:
        The markdown.

    Raises:
        KeyError: If ``only`` names no section.
    """
    found = sections()
    if only is not None:
        return table(found[only], only)
    parts = []
    for key, cls in found.items():
        summary = (cls.__doc__ or "").strip().split("\n\n")[0]
        title = f"`{key}`" if key else "The top level"
        parts.append(f"### {title}\n\n{_cell(summary)}\n\n{table(cls, key)}\n")
    return "\n".join(parts)
