"""The concepts page's registry table, rendered from the registry at build time
(``docs/hooks.py``): a row per kind (``dqnlib.registry.KINDS``) with the factory's call, as the
registry's docstring gives it, and the built-in names registered under it, each with the
arguments its factory takes beyond the builder's context.
"""

from __future__ import annotations

import inspect
import re

import dqnlib  # noqa: F401  (registers the built-in parts)
from dqnlib import registry

HEADER = "| kind | factory | built in (`dqnlib.registry.builtins`) |\n|---|---|---|"
CONTEXT = {"observation_space", "n_actions", "in_features", "dueling", "aggregator", "linear"}
CONTEXT |= {"seed", "settings", "args"}
ENTRY = re.compile(r"^- ((?:``\w+``(?:, )?)+): (.*)$")


def calls() -> dict[str, str]:
    """Each kind's factory call, from the ``- ``kind``: call`` lines of the registry's docstring
    (a line may name several kinds; its indented lines continue it)."""
    found: dict[str, str] = {}
    kinds: list[str] = []
    for line in (registry.__doc__ or "").split("\n"):
        match = ENTRY.match(line)
        if match:
            kinds = re.findall(r"``(\w+)``", match.group(1))
            found.update(zip(kinds, _per_kind(match.group(2), len(kinds)), strict=True))
        elif line.startswith("  ") and kinds:
            found.update({kind: found[kind] + " " + line.strip() for kind in kinds})
        else:
            kinds = []
    return found


def _per_kind(call: str, count: int) -> list[str]:
    """``f(...)`` -> a / b`` shared by two kinds as ``f(...) -> a`` and ``f(...) -> b``."""
    head, arrow, tail = call.rpartition("-> ")
    results = tail.split(" / ")
    if count > 1 and arrow and len(results) == count:
        return [head + arrow + result for result in results]
    return [call] * count


def _arguments(kind: str, name: str) -> list[str]:
    try:
        parameters = inspect.signature(registry.lookup(kind, name)).parameters
    except (TypeError, ValueError):
        return []
    return [
        p for p, spec in parameters.items() if p not in CONTEXT and spec.kind != spec.VAR_KEYWORD
    ]


def _builtin(kind: str) -> list[str]:
    """Names of ``kind`` that dqnlib itself registers (a user's module may add others)."""
    return [
        name
        for name in registry.names(kind)
        if _origin(registry.lookup(kind, name)).startswith("dqnlib.")
    ]


def _origin(factory: object) -> str:
    """Where a factory is defined (a ``functools.partial``: where its function is)."""
    return registry.origin(getattr(factory, "func", factory))


def _name(kind: str, name: str) -> str:
    args = _arguments(kind, name)
    return f"`{name}`" + (f" ({', '.join(f'`{a}`' for a in args)})" if args else "")


def _rst(text: str) -> str:
    """The docstring's ``code`` as markdown's `code`, and its table pipes escaped."""
    return text.replace("``", "`").replace("|", "\\|")


def render() -> str:
    """The table: one row per kind, in ``KINDS`` order."""
    factory = calls()
    missing = [kind for kind in registry.KINDS if kind not in factory]
    if missing:
        raise KeyError(f"the registry's docstring gives no factory call for {missing}")
    rows = [
        f"| `{kind}` | {_rst(factory[kind])} | "
        f"{', '.join(_name(kind, name) for name in _builtin(kind))} |"
        for kind in registry.KINDS
    ]
    return "\n".join([HEADER, *rows])
