"""What every config section shares: the error type, the check helper and named parts."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration value or key is invalid; the message names the key."""


def check(ok: bool, key: str, allowed: str, value: Any) -> None:
    """Raise ``ConfigError("KEY must be ALLOWED, got VALUE")`` unless ``ok``.

    Args:
        ok: Whether the value is valid.
        key: The config key, for the message.
        allowed: What the key must be, for the message.
        value: The value, for the message.

    Raises:
        ConfigError: If not ``ok``.
    """
    if not ok:
        raise ConfigError(f"{key} must be {allowed}, got {value!r}")


@dataclass
class PartSpec:
    """A part chosen by registered name, with the arguments its factory takes.

    In a config it is ``{"name": ..., "args": {...}}``, or a bare string without arguments;
    ``--set SECTION.FIELD.args.KEY=VALUE`` reaches one argument.
    """

    name: str
    """The registered name."""
    args: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the factory; default none."""

    def validate(self, prefix: str) -> None:
        """Check that a name is given.

        Args:
            prefix: The key the error message names.

        Raises:
            ConfigError: If ``name`` is empty.
        """
        check(bool(self.name), f"{prefix}.name", "a registered name", self.name)

    def to_json(self) -> str | dict[str, Any]:
        """The bare name when there are no arguments, else the full mapping."""
        return {"name": self.name, "args": dict(self.args)} if self.args else self.name


def read_json_object(path: Path, what: str) -> dict[str, Any]:
    """The JSON object in ``path``; ``ConfigError`` naming ``what`` when it is unreadable,
    not JSON, or not an object.

    Args:
        path: The file.
        what: What the file is, for the message (e.g. "preset file").

    Returns:
        The object.

    Raises:
        ConfigError: If the file is unreadable, not JSON, or not an object.
    """
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ConfigError(f"{what} {path} is unreadable: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{what} {path} must hold a JSON object, got {type(data).__name__}")
    return data
