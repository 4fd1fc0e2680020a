"""The documentation site builds with ``mkdocs build --strict`` (skipped without mkdocs)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytest.importorskip("mkdocs")
pytest.importorskip("material")
pytest.importorskip("mkdocstrings_handlers.python")


def test_mkdocs_build_strict(tmp_path):
    site = tmp_path / "site"
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert result.returncode == 0, result.stdout + result.stderr
    for page in ("index.html", "recipes/index.html", "cli/index.html", "api/replay/index.html"):
        assert (site / page).is_file(), page
    recipes = (site / "recipes" / "index.html").read_text()
    assert (
        "ClippedDoubleQTarget" in recipes and "--8&lt;--" not in recipes
    )  # snippets were included, not left as markers
    replay = (site / "api" / "replay" / "index.html").read_text()
    assert "PartitionedReplay" in replay and "update_priorities" in replay  # mkdocstrings ran
    concepts = (site / "concepts" / "index.html").read_text()
    assert 'class="mermaid"' in concepts


def test_result_tables_show_counts_in_full_and_fractions_short():
    import importlib.util

    spec = importlib.util.spec_from_file_location("hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    assert hooks._short("1.315e+04") == "13,150" and hooks._short("5308") == "5,308"
    assert hooks._short("0.6517") == "0.652" and hooks._short("101.5") == "102"
    assert hooks._short("True") == "True" and hooks._short("[1, 2]") == "[1, 2]"
