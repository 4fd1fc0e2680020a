"""Every public function, method and class the API reference exposes describes its parameters.

The objects are those the ``:::`` directives of ``docs/api/*.md`` render: a directive's object,
and for a module its members as mkdocstrings shows them (names not starting with ``_``, defined
in that module, or listed in its ``__all__``; a directive's ``options: members:`` list narrows
them), for a class its own (not inherited) public methods and nested classes. Each of them that
takes parameters (besides ``self``/``cls``; ``*args``/``**kwargs`` are skipped) needs a
Google-style ``Args:`` section, parsed with griffe, naming each parameter and nothing that is
not one. A class may document its ``__init__``'s parameters in its own docstring or in
``__init__``'s (the site merges the two, ``merge_init_into_class``); a NamedTuple documents
its fields as ``Attributes:`` (griffe checks no ``Args:`` of one). A config section (a
dataclass of ``dqnlib.config``) is documented by its field declarations instead: every field
needs the attribute docstring below it (``dqnlib.config.fields.field_docs``), and no ``Args:``
repeats them.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import inspect
import logging
import re
from pathlib import Path

import pytest

from dqnlib.config.fields import field_docs

griffe = pytest.importorskip("griffe")

ROOT = Path(__file__).resolve().parents[1]
API_PAGES = sorted((ROOT / "docs" / "api").glob("*.md"))
DISTRIBUTED = "dqnlib.distributed"

_DIRECTIVE = re.compile(r"^:::\s*(\S+)\s*$")


def directives() -> list[tuple[str, list[str] | None]]:
    """Each ``::: path`` of the API pages with its ``options: members:`` list (or ``None``)."""
    found = []
    for page in API_PAGES:
        lines = page.read_text().splitlines()
        for i, line in enumerate(lines):
            match = _DIRECTIVE.match(line)
            if not match:
                continue
            members = None
            j = i + 1
            while j < len(lines) and (lines[j].startswith(" ") or not lines[j].strip()):
                if lines[j].strip() == "members:":
                    members = []
                    k = j + 1
                    while k < len(lines) and lines[k].strip().startswith("- "):
                        members.append(lines[k].strip()[2:].strip())
                        k += 1
                if not lines[j].strip() and j + 1 < len(lines) and not lines[j + 1].startswith(" "):
                    break
                j += 1
            found.append((match.group(1), members))
    return found


def resolve(path: str):
    """Import the object a directive names (a module, or an attribute path inside one)."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        candidate = ".".join(parts[:cut])
        try:
            obj = importlib.import_module(candidate)
        except ModuleNotFoundError as err:
            if err.name != candidate:  # a module it imports is missing: not a shorter path
                raise
            continue
        for name in parts[cut:]:
            obj = getattr(obj, name)
        return obj
    raise ImportError(path)


def _module_members(module, members: list[str] | None):
    names = getattr(module, "__all__", None)
    exported = set(names) if names is not None else set()
    for name, obj in vars(module).items():
        if members is not None:
            if name in members:
                yield f"{module.__name__}.{name}", obj
            continue
        if name.startswith("_") or inspect.ismodule(obj):
            continue
        if getattr(obj, "__module__", None) == module.__name__ or name in exported:
            yield f"{module.__name__}.{name}", obj


def _class_members(cls):
    for name, raw in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(raw, (staticmethod, classmethod)):
            raw = raw.__func__
        if inspect.isfunction(raw) or inspect.isclass(raw):
            yield f"{cls.__module__}.{cls.__qualname__}.{name}", raw


def public_objects() -> dict[str, object]:
    """Every function and class (with their public methods) the API pages render, by path."""
    found: dict[str, object] = {}

    def visit(path, obj):
        if inspect.isclass(obj):
            if path in found:
                return
            found[path] = obj
            for sub_path, sub in _class_members(obj):
                visit(sub_path, sub)
        elif inspect.isfunction(obj):
            found.setdefault(path, obj)

    for path, members in directives():
        obj = resolve(path)
        if inspect.ismodule(obj):
            for sub_path, sub in _module_members(obj, members):
                visit(sub_path, sub)
        else:
            visit(path, obj)
    # an object re-exported (listed in another module's ``__all__``) is checked once: by the
    # path it is defined at where a page shows it there, else by the first path it was found at
    by_object: dict[int, str] = {}
    for path, obj in found.items():
        home = f"{obj.__module__}.{obj.__qualname__}"
        if id(obj) not in by_object or path == home:
            by_object[id(obj)] = path
    return {path: found[path] for path in by_object.values()}


def _parameters(obj) -> list[str] | None:
    """The parameters to document (``None``: a class whose signature is not its own to show)."""
    if inspect.isclass(obj) and (
        issubclass(obj, (enum.Enum, BaseException)) or getattr(obj, "_is_protocol", False)
    ):
        return None
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return None
    skipped = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    names = [p.name for p in signature.parameters.values() if p.kind not in skipped]
    if _is_method(obj) and names and names[0] in ("self", "cls"):
        names = names[1:]
    return names


def _is_method(obj) -> bool:
    """A function defined in a class body (its first parameter is ``self`` or ``cls``, unless
    a staticmethod's, which the check does not drop unless it has one of those names)."""
    if not inspect.isfunction(obj):
        return False
    outer = obj.__qualname__.rpartition(".")[0]
    return bool(outer) and not outer.endswith("<locals>")


def _variadic(obj) -> set[str]:
    try:
        parameters = inspect.signature(obj).parameters.values()
    except (TypeError, ValueError):
        return set()
    skipped = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    return {p.name for p in parameters if p.kind in skipped}


def _takes_var_keyword(obj) -> bool:
    try:
        parameters = inspect.signature(obj).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters)


def _docstrings(obj) -> list[str]:
    docs = [obj.__doc__ or ""]
    if inspect.isclass(obj):
        init = vars(obj).get("__init__")
        if init is not None and init.__doc__:
            docs.append(init.__doc__)
    return [inspect.cleandoc(doc) for doc in docs if doc]


def _is_named_tuple(obj) -> bool:
    return inspect.isclass(obj) and issubclass(obj, tuple) and hasattr(obj, "_fields")


def documented_args(text: str, kinds=("parameters",)) -> list[str] | None:
    """The names an ``Args:`` section of a Google-style docstring lists (``None``: no section).

    ``kinds`` names the griffe section kinds read (``attributes`` too for a NamedTuple: griffe
    gives its generated constructor no parameters to check an ``Args:`` section against, so
    a strict site build would fail on one; its fields are documented as ``Attributes:``).
    """
    logger = logging.getLogger("griffe")
    level = logger.level
    logger.setLevel(logging.CRITICAL)  # no parent to check names against: not griffe's job here
    try:
        sections = griffe.Docstring(text).parse("google")
    finally:
        logger.setLevel(level)
    names = None
    for section in sections:
        if section.kind.value in kinds:
            names = (names or []) + [p.name.lstrip("*") for p in section.value]
    return names


def _config_section(obj) -> bool:
    """A dataclass of the config package: its fields document themselves."""
    return (
        inspect.isclass(obj)
        and dataclasses.is_dataclass(obj)
        and obj.__module__.startswith("dqnlib.config")
    )


def section_problems(path: str, cls) -> list[str]:
    """``path: problem`` for each field of a config section without its doc, and for an
    ``Args:`` section repeating them."""
    docs = field_docs(cls)
    fields = [f.name for f in dataclasses.fields(cls) if f.init]
    problems = [f"{path}: field {name} has no doc" for name in fields if not docs.get(name)]
    if any(documented_args(doc) is not None for doc in _docstrings(cls)):
        problems.append(f"{path}: Args repeats the fields' docs")
    return problems


def undocumented(objects: dict[str, object]) -> list[str]:
    """``path: problem`` for each object whose ``Args:`` misses or misnames a parameter (a
    config section: see ``section_problems``)."""
    problems = []
    for path, obj in sorted(objects.items()):
        if _config_section(obj):
            problems += section_problems(path, obj)
            continue
        wanted = _parameters(obj)
        if not wanted:
            continue
        listed = None
        kinds = ("parameters", "attributes") if _is_named_tuple(obj) else ("parameters",)
        for doc in _docstrings(obj):
            names = documented_args(doc, kinds)
            if names is not None:
                listed = (listed or []) + names
        if listed is None:
            problems.append(f"{path}: no Args section (parameters {', '.join(wanted)})")
            continue
        missing = [name for name in wanted if name not in listed]
        extra = [name for name in listed if name not in wanted and name not in _variadic(obj)]
        if _takes_var_keyword(obj):
            extra = []  # any other name may be a keyword it passes on
        if missing:
            problems.append(f"{path}: Args misses {', '.join(missing)}")
        if extra:
            problems.append(f"{path}: Args names {', '.join(extra)}, not a parameter")
    return problems


def _split() -> tuple[dict[str, object], dict[str, object]]:
    objects = public_objects()
    inside = {p: o for p, o in objects.items() if p.startswith(DISTRIBUTED + ".")}
    outside = {p: o for p, o in objects.items() if p not in inside}
    return outside, inside


def test_the_check_sees_the_api_pages_and_catches_a_misnamed_parameter():
    outside, inside = _split()
    assert "dqnlib.agents.dqn_agent.DQNAgent" in outside
    assert "dqnlib.agents.dqn_agent.DQNAgent.update" in outside
    assert "dqnlib.agents.learner.QLearner.learn" in outside
    assert "dqnlib.run.resume.resume_trainer" in outside
    assert "dqnlib.run.resume.CHANGEABLE" not in outside  # a constant: nothing to document
    assert any(path.startswith(DISTRIBUTED) for path in inside)

    def good(alpha, beta=1):
        """Summary.

        Args:
            alpha: First.
            beta: Second.
        """

    def misnamed(alpha, beta=1):
        """Summary.

        Args:
            alpha: First.
            betta: Second.
        """

    def bare(alpha):
        """Summary."""

    class Thing:
        """Summary.

        Args:
            size: How big.
        """

        def __init__(self, size, colour):
            pass

    def maker(cls, size):
        """Summary.

        Args:
            size: How big.
        """

    assert undocumented({"good": good}) == []
    assert undocumented({"maker": maker}) == ["maker: Args misses cls"]
    assert undocumented({"misnamed": misnamed}) == [
        "misnamed: Args misses beta",
        "misnamed: Args names betta, not a parameter",
    ]
    assert undocumented({"bare": bare}) == ["bare: no Args section (parameters alpha)"]
    assert undocumented({"Thing": Thing}) == ["Thing: Args misses colour"]


def test_a_config_section_is_documented_by_its_fields():
    outside, _ = _split()
    assert "dqnlib.config.running.TrainConfig" in outside

    @dataclasses.dataclass
    class Section:
        """Summary.

        Args:
            size: How big.
        """

        size: int = 1
        """How big."""
        colour: str = "red"

    assert section_problems("Section", Section) == [
        "Section: field colour has no doc",
        "Section: Args repeats the fields' docs",
    ]


def test_every_public_parameter_is_documented():
    outside, _ = _split()
    problems = undocumented(outside)
    assert not problems, "\n".join(problems)


def test_every_public_parameter_of_distributed_is_documented():
    _, inside = _split()
    problems = undocumented(inside)
    assert not problems, "\n".join(problems)
