"""Prose identifiers linked into the API reference (``docs/hooks.py``).

The objects the API pages render are those their ``::: path`` directives name: a module, and
for a module its public members (its ``__all__``, or the public names it defines). ``index()``
maps every name a guide may use for one of them to the identifier mkdocstrings renders it
under: its documented path, any ``dqnlib.*`` path that re-exports it, and its bare name where
only one documented object has it (a class, or a function whose name has an underscore).
``link()`` turns each inline ``<code>NAME</code>`` (or ``NAME()``) of a page's HTML that the
index knows into an optional autorefs reference, so a name the reference does not render
stays plain text and nothing warns.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path
from types import ModuleType

API = Path(__file__).resolve().parent / "api"
DIRECTIVE = re.compile(r"^:::\s*(\S+)\s*$", re.MULTILINE)
CODE = re.compile(r"<code>([A-Za-z_][\w.]*)(\(\))?</code>")
SKIP = re.compile(r"<(pre|a|h[1-6])\b.*?</\1>", re.DOTALL)


def _members(module: ModuleType) -> dict[str, object]:
    names = getattr(module, "__all__", None)
    if names is None:
        names = [
            name
            for name, value in vars(module).items()
            if not name.startswith("_") and getattr(value, "__module__", None) == module.__name__
        ]
    return {name: getattr(module, name) for name in names if hasattr(module, name)}


def _documented() -> dict[str, object]:
    """Identifier -> object of everything the API pages render."""
    found: dict[str, object] = {}
    for page in sorted(API.glob("*.md")):
        for path in DIRECTIVE.findall(page.read_text()):
            try:
                module = importlib.import_module(path)
            except ImportError:
                continue
            found[path] = module
            for name, value in _members(module).items():
                if inspect.isclass(value) or inspect.isfunction(value):
                    found[f"{path}.{name}"] = value
    return found


def _modules() -> list[ModuleType]:
    import dqnlib

    names = [info.name for info in pkgutil.walk_packages(dqnlib.__path__, "dqnlib.")]
    return [dqnlib] + [
        importlib.import_module(name) for name in names if "._" not in name and _importable(name)
    ]


def _importable(name: str) -> bool:
    try:
        importlib.import_module(name)
    except ImportError:
        return False
    return True


def index() -> dict[str, str]:
    """Every name a page may use for a rendered object -> its rendered identifier."""
    documented = _documented()
    by_object: dict[int, str] = {}
    for identifier, value in documented.items():
        by_object.setdefault(id(value), identifier)
    names = {identifier: identifier for identifier in documented}
    for module in _modules():
        for name, value in vars(module).items():
            if not name.startswith("_") and id(value) in by_object:
                names.setdefault(f"{module.__name__}.{name}", by_object[id(value)])
    bare: dict[str, set[str]] = {}
    for identifier, value in documented.items():
        short = identifier.rsplit(".", 1)[-1]
        if inspect.isclass(value) or (inspect.isfunction(value) and "_" in short):
            bare.setdefault(short, set()).add(by_object[id(value)])
    names.update({short: ids.pop() for short, ids in bare.items() if len(ids) == 1})
    return names


def link(html: str, names: dict[str, str]) -> str:
    """Inline code naming a rendered object as an optional cross-reference, outside code
    blocks, links and headings."""

    def code(match: re.Match) -> str:
        identifier = names.get(match.group(1))
        if identifier is None:
            return match.group(0)
        return f'<autoref identifier="{identifier}" optional>{match.group(0)}</autoref>'

    out, last = [], 0
    for skip in SKIP.finditer(html):
        out.append(CODE.sub(code, html[last : skip.start()]))
        out.append(skip.group(0))
        last = skip.end()
    out.append(CODE.sub(code, html[last:]))
    return "".join(out)
