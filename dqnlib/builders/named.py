"""Config records of parts: the name a config gives a part passed as an object, and the part
a config names, built from the registry."""

from __future__ import annotations

from typing import Any

from dqnlib import registry
from dqnlib.config import Config, ConfigError
from dqnlib.config.base import PartSpec

OBJECT = "object:"
"""Prefix of a part name recording an object passed in Python (never registered)."""


def record_part(config: Config, kind: str, part: Any) -> PartSpec:
    """The config's record of an injected part: its registered name when it is a registered
    factory, else ``object:<import path>`` (also listed in ``config.objects``).

    Args:
        config: The run's config (``objects`` gets the import path of an unregistered part).
        kind: The part's kind (``"network"``, ``"sampler"``, ...).
        part: The object or factory given.

    Returns:
        The record to put where the config names that part.
    """
    for name in registry.names(kind):
        if registry.lookup(kind, name) is part:
            return PartSpec(name)
    path = registry.origin(part)
    config.objects[kind] = path
    return PartSpec(OBJECT + path)


def build_named(kind: str, spec: PartSpec, key: str, **context: Any) -> Any:
    """The part a config names: the registered factory ``spec.name`` called with its args.

    Args:
        kind: The part's kind.
        spec: The config's name and args.
        key: The config key, for the error message.
        **context: What the factory takes besides the args (a seed, the spaces).

    Returns:
        The part.

    Raises:
        ConfigError: If the name is unknown, its args do not fit, or the config records a part
            that was given as a Python object.
    """
    if spec.name.startswith(OBJECT):
        raise ConfigError(
            f"{key} was a Python object ({spec.name.removeprefix(OBJECT)}) passed to "
            "build_trainer: a config cannot rebuild it; register a factory with "
            f"dqnlib.register({kind!r}, NAME, factory) and name it in the config"
        )
    try:
        return registry.build(kind, spec.name, spec.args, **context)
    except registry.RegistryError as err:
        raise ConfigError(f"{key}: {err}") from None
