"""The floor plan the package keeps (docs/contributing.md draws it): no import cycle, lazy
imports counted; a config package that imports no runtime part; a short top level; small
files; old import paths that still work, with a warning."""

from __future__ import annotations

import ast
import importlib
import sys
import warnings
from pathlib import Path

import pytest

import dqnlib

PACKAGE = Path(dqnlib.__file__).resolve().parent

EXEMPT_CYCLES = [{"dqnlib.replay.sum_tree", "dqnlib.replay.compiled_sum_tree"}]
"""The compiled sum tree's backend choice: the numpy tree picks the numba one when installed."""


def module_names(package: Path) -> dict[str, Path]:
    """Every module of ``package`` by dotted name (a package by its own name)."""
    names = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(package.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def _type_checking_only(tree: ast.Module) -> set[int]:
    """Line numbers of imports under ``if TYPE_CHECKING:`` (never run)."""
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            lines |= {sub.lineno for sub in ast.walk(node) if hasattr(sub, "lineno")}
    return lines


def import_graph(package: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its body (functions included),
    ``TYPE_CHECKING`` blocks aside. ``from pkg import name`` points at ``pkg.name`` when that
    is a module, else at ``pkg``; importing a submodule does not count its parent packages."""
    names = module_names(package)

    def known(name: str) -> str | None:
        while name and name not in names:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {name: set() for name in names}
    for name, path in names.items():
        tree = ast.parse(path.read_text())
        skip, is_package = _type_checking_only(tree), path.name == "__init__.py"
        for node in ast.walk(tree):
            if getattr(node, "lineno", None) in skip:
                continue
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    here = name.split(".") if is_package else name.split(".")[:-1]
                    base = ".".join(here[: len(here) - node.level + 1] + ([base] if base else []))
                subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in names]
                targets = subs + ([base] if len(subs) < len(node.names) else [])
            for target in targets:
                found = known(target)
                if found is not None and found != name:
                    graph[name].add(found)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[set[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in graph[node]:
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                component.add(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(component)

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(graph)))
    try:
        for node in graph:
            if node not in index:
                visit(node)
    finally:
        sys.setrecursionlimit(limit)
    return found


def test_the_cycle_check_finds_a_lazy_cycle_and_ignores_type_checking(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg.b import f\n")
    (pkg / "b.py").write_text("def f():\n    from pkg import c\n")
    (pkg / "c.py").write_text("import pkg.a\n")
    (pkg / "d.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.a\n"
    )
    graph = import_graph(pkg)
    assert cycles(graph) == [{"pkg.a", "pkg.b", "pkg.c"}]
    assert graph["pkg.d"] == set()


def test_no_import_cycle_inside_the_package():
    found = [c for c in cycles(import_graph(PACKAGE)) if c not in EXEMPT_CYCLES]
    assert not found, f"import cycles: {[sorted(c) for c in found]}"


ROWS = [
    ("cli", "experiments", "__main__"),
    ("", "run.resume", "policies"),  # "": dqnlib/__init__, the public face
    ("launch",),
    ("distributed",),
    (
        "builders",
        "registry.builtins",
        "run.files",
        "run.outputs",
        "model_io",
        "offline.record",
        "offline.export",
    ),
    ("training",),
    ("collector", "episodes", "offline.source"),
    ("agents", "evaluation", "export"),
    (
        "update_rule",
        "rules",
        "networks",
        "replay",
        "exploration",
        "target_update",
        "presets",
        "envs",
        "wrappers",
        "offline",
    ),
    (
        "run.log",
        "run.checkpoint",
        "run.lock",
        "run.faults",
        "run.serialization",
        "run.signals",
        "run",
    ),
    ("math", "config", "registry", "spaces", "schedules", "visual", "_moved", "_version"),
]
"""docs/contributing.md's floor plan, top to bottom: a module imports from its own row and
the rows below it. A name is a module or a package (its modules too, unless a longer name
places them); ``run`` alone is the package's ``__init__``."""


def layer_of(module: str) -> int:
    """The row of a module of dqnlib (the longest name of ``ROWS`` that holds it)."""
    inner = module.removeprefix("dqnlib").removeprefix(".")
    found = [
        (len(name), row)
        for row, names in enumerate(ROWS)
        for name in names
        if inner == name or (name not in ("", "run") and inner.startswith(f"{name}."))
    ]
    assert found, f"{module} is in no row of ROWS (docs/contributing.md's floor plan)"
    return max(found)[1]


def test_every_import_points_down_the_floor_plan():
    up = [
        f"{module} -> {target}"
        for module, targets in import_graph(PACKAGE).items()
        for target in targets
        if layer_of(target) < layer_of(module)
    ]
    assert not up, f"imports that point up a row of docs/contributing.md's floor plan: {up}"


def test_the_layer_check_finds_an_import_that_points_up():
    assert layer_of("dqnlib.replay.buffer") > layer_of("dqnlib.training.trainer")
    assert layer_of("dqnlib.run.resume") < layer_of("dqnlib.run") < layer_of("dqnlib.config")
    assert layer_of("dqnlib") == 1 and layer_of("dqnlib.registry.builtins") == 4


def test_the_config_package_imports_no_runtime_part():
    """Config is data at the bottom: it may read the registry of names, nothing else."""
    graph = import_graph(PACKAGE)
    for name, targets in graph.items():
        if name == "dqnlib.config" or name.startswith("dqnlib.config."):
            runtime = {t for t in targets if not t.startswith("dqnlib.config")}
            assert runtime <= {"dqnlib.registry"}, f"{name} imports {sorted(runtime)}"


def test_the_top_level_is_short():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= 15, top


def test_files_are_at_most_400_lines():
    over = {
        str(p.relative_to(PACKAGE)): lines
        for p in PACKAGE.rglob("*.py")
        if (lines := len(p.read_text().splitlines())) > 400
    }
    assert not over, f"files over 400 lines (split them, one job each): {over}"


def test_one_trainer_class():
    trainers = sorted(
        f"{path.relative_to(PACKAGE)}:{node.name}"
        for path in PACKAGE.rglob("*.py")
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.ClassDef) and node.name.endswith("Trainer")
    )
    assert trainers == ["training/trainer.py:Trainer"]


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("dqnlib.loop", "dqnlib.training.trainer"),
        ("dqnlib.run_dir", "dqnlib.run.resume"),
        ("dqnlib.targets", "dqnlib.math.targets"),
        ("dqnlib.envs.pick.shipped", "dqnlib.policies.shipped"),
        ("dqnlib.build", "dqnlib.builders"),
    ],
)
def test_a_moved_module_imports_as_itself_with_a_warning(old, new):
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} moved to {new}"):
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)
    assert module.__spec__.name == new  # the alias leaves the module's own spec


def test_moved_names_still_resolve_from_their_old_module():
    from dqnlib.launch import build_trainer
    from dqnlib.rules.td import TDRule

    with pytest.warns(DeprecationWarning, match="dqnlib.update_rule.TDRule moved"):
        from dqnlib.update_rule import TDRule as OldTDRule
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import dqnlib.build

        assert dqnlib.build.build_trainer is build_trainer
    assert OldTDRule is TDRule
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        dqnlib.update_rule.nothing  # noqa: B018
