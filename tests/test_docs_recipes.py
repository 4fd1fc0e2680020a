"""Every docs recipe runs and passes its own assertions; the CLI page matches the parser."""

from __future__ import annotations

import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
RECIPES = sorted((DOCS / "recipes").glob("*.py"))


def test_every_recipe_is_on_the_recipes_page():
    page = (DOCS / "recipes.md").read_text()
    included = set(re.findall(r'--8<-- "([\w.]+\.py)"', page))
    assert included == {path.name for path in RECIPES}


@pytest.mark.parametrize("path", RECIPES, ids=[p.stem for p in RECIPES])
def test_recipe_runs(path, capsys):
    runpy.run_path(str(path), run_name="__main__")  # each recipe asserts its own outcome
    assert capsys.readouterr().out.strip(), f"{path.name} printed nothing"


def test_cli_page_matches_the_parser():
    result = subprocess.run(
        [sys.executable, str(DOCS / "gen_cli.py"), "--check"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr


def test_cli_page_documents_every_command_and_option():
    from dqnlib.cli import build_parser

    page = (DOCS / "cli.md").read_text()
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    for name, command in commands.items():
        assert f"## dqnlib {name}\n" in page
        for action in command._actions:
            for flag in action.option_strings:
                assert flag in page, f"{name} {flag} missing from docs/cli.md"
