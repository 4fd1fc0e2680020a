"""A config field is declared once: ``name: Annotated[type, constraint, ...] = default`` with its
doc as the attribute docstring below it. ``check_fields`` validates a section from those
declarations and ``field_docs`` reads the docs back for the parameter tables (docs/hooks.py).

A constraint is an object with ``ok(value) -> bool`` whose ``str`` says what the value must be
("KEY must be ALLOWED, got VALUE"); a ``None`` value of an optional field skips it.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import itertools
import operator
import textwrap
import types
import typing
from dataclasses import dataclass
from typing import Any, Literal, Protocol

from dqnlib import registry
from dqnlib.config.base import check
from dqnlib.config.parse import coerce


class Constraint(Protocol):
    """What a field's value must be: ``ok(value)``; ``str(constraint)`` says it in words."""

    def ok(self, value: Any) -> bool:
        """Whether ``value`` meets the constraint.

        Args:
            value: The field's value (never None).
        """
        ...


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(x)


@dataclass(frozen=True)
class Ge:
    """At least ``bound``."""

    bound: float
    """The smallest value allowed."""

    def ok(self, value: Any) -> bool:
        """Whether ``value >= bound``.

        Args:
            value: The value.
        """
        return value >= self.bound

    def __str__(self) -> str:
        return f">= {_number(self.bound)}"


@dataclass(frozen=True)
class Gt:
    """More than ``bound``."""

    bound: float
    """The value must exceed this."""

    def ok(self, value: Any) -> bool:
        """Whether ``value > bound``.

        Args:
            value: The value.
        """
        return value > self.bound

    def __str__(self) -> str:
        return f"> {_number(self.bound)}"


@dataclass(frozen=True)
class Within:
    """In an interval, each end closed or open (``ends``: ``"[]"``, ``"(]"``, ``"()"``...)."""

    low: float
    """The lower end."""
    high: float
    """The upper end."""
    ends: str = "[]"
    """``[`` or ``(`` then ``]`` or ``)``: closed or open at each end."""

    def ok(self, value: Any) -> bool:
        """Whether ``value`` lies in the interval.

        Args:
            value: The value.
        """
        above = value >= self.low if self.ends[0] == "[" else value > self.low
        below = value <= self.high if self.ends[1] == "]" else value < self.high
        return above and below

    def __str__(self) -> str:
        return f"in {self.ends[0]}{_number(self.low)}, {_number(self.high)}{self.ends[1]}"


@dataclass(frozen=True)
class NonEmpty:
    """A list with at least one item."""

    def ok(self, value: Any) -> bool:
        """Whether ``value`` has items.

        Args:
            value: The value.
        """
        return len(value) > 0

    def __str__(self) -> str:
        return "non-empty"


@dataclass(frozen=True)
class Each:
    """Every item of a list meets ``item`` (a value that is not a list is not checked)."""

    item: Constraint
    """The constraint on each item."""

    def ok(self, value: Any) -> bool:
        """Whether every item meets the constraint.

        Args:
            value: The value.
        """
        return not isinstance(value, (list, tuple)) or all(self.item.ok(v) for v in value)

    def __str__(self) -> str:
        return f"a list of values {self.item}"


@dataclass(frozen=True)
class Registered:
    """A name registered as ``kind`` (``dqnlib.register``), or one of ``also``."""

    kind: str
    """The registry's kind."""
    also: tuple[str, ...] = ()
    """Names allowed besides the registered ones (e.g. the plain head ``q``)."""

    def ok(self, value: Any) -> bool:
        """Whether ``value`` is one of the names.

        Args:
            value: The value.
        """
        return value in self.choices()

    def choices(self) -> tuple[str, ...]:
        """The names allowed now."""
        return (*self.also, *registry.names(self.kind))

    def __str__(self) -> str:
        return f"one of {self.choices()}"


def split_optional(hint: Any) -> tuple[Any, bool]:
    """The hint without ``None``, and whether ``None`` is allowed.

    Args:
        hint: A field's type hint.

    Returns:
        The hint less ``None``, and whether it held ``None``.
    """
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = tuple(a for a in args if a is not type(None))
        return functools.reduce(operator.or_, rest), True
    return hint, False


def _scalar(hint: Any) -> bool:
    """Whether a value of ``hint`` is a number, string, flag or Literal (checked by type)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return all(_scalar(a) for a in typing.get_args(hint))
    return hint in (int, float, bool, str) or typing.get_origin(hint) is Literal


def constraints(cls: type) -> dict[str, tuple[Constraint, ...]]:
    """Each field's constraints, from its ``Annotated`` type.

    Args:
        cls: A config section (a dataclass).

    Returns:
        The constraints by field name (empty for an unconstrained field).
    """
    hints = typing.get_type_hints(cls, include_extras=True)
    return {f.name: _metadata(hints[f.name]) for f in dataclasses.fields(cls)}


def _metadata(hint: Any) -> tuple[Constraint, ...]:
    """The constraints of ``Annotated[T | None, ...]``, and of ``Annotated[T, ...] | None``
    too (so a constraint is never lost to where ``None`` was written)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return tuple(m for arg in typing.get_args(hint) for m in getattr(arg, "__metadata__", ()))
    return getattr(hint, "__metadata__", ())


def check_fields(section: Any, prefix: str) -> None:
    """Check every field of ``section`` against its declaration: its type (numbers, strings,
    flags, Literals), its constraints, and a nested section's or named part's own ``validate``.

    Args:
        section: A config section (a dataclass instance).
        prefix: The section's key, put before each field's name in the messages ("" at the top).

    Raises:
        ConfigError: Naming the first bad key.
    """
    hints = typing.get_type_hints(type(section))
    for name, rules in constraints(type(section)).items():
        key, value = f"{prefix}.{name}" if prefix else name, getattr(section, name)
        hint, optional = split_optional(hints[name])
        if value is None and optional:
            continue
        if _scalar(hint):
            coerce(value, hint, key)
        for rule in rules:
            check(rule.ok(value), key, f"{rule} or null" if optional else str(rule), value)
        items = value if isinstance(value, list) else [value]
        for i, item in enumerate(items):
            if hasattr(item, "validate"):
                item.validate(f"{key}[{i}]" if isinstance(value, list) else key)


class Section:
    """A config section checked from its declarations alone: ``validate`` is
    ``check_fields`` (a section with rules across its fields writes its own). The subclass
    names its key, the default prefix of the messages: ``class TrainConfig(Section,
    key="train")``.
    """

    key: typing.ClassVar[str] = ""

    def __init_subclass__(cls, key: str = "", **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.key = key

    def validate(self, prefix: str | None = None) -> None:
        """Check every field against its declaration.

        Args:
            prefix: The section's key in the messages; None: the class's ``key``.

        Raises:
            ConfigError: Naming the first bad key.
        """
        check_fields(self, self.key if prefix is None else prefix)


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Each field's doc: the attribute docstring below its declaration, read from the source
    (as mkdocstrings reads it); a field without one is missing.

    Args:
        cls: A config section (a dataclass).

    Returns:
        The docs by field name, each as written (dedented).
    """
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, after in itertools.pairwise(body):
        documented = isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and documented:
            docs[node.target.id] = inspect.cleandoc(after.value.value)
    return docs
