"""What the tests and docs read is in the repository: no file under the folders a clean clone
needs is ignored by git (tests/data/v0.2.0/dist once was, by a `dist/` rule meant for wheels,
so the suite passed here and failed on a fresh clone)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NEEDED = ["dqnlib", "tests", "docs", "examples", "benchmarks/results", ".ci"]


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=False)


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_no_file_a_clean_clone_needs_is_ignored_by_git():
    if _git("rev-parse", "--is-inside-work-tree").stdout.strip() != "true":
        pytest.skip("not a git checkout")
    listed = _git("ls-files", "--others", "--ignored", "--exclude-standard", "--", *NEEDED)
    ignored = [
        line
        for line in listed.stdout.splitlines()
        if "__pycache__" not in line
        and not line.endswith((".pyc", ".pyo"))
        and ".egg-info" not in line
    ]
    assert ignored == [], f"ignored by .gitignore, so missing from a clean clone: {ignored[:10]}"


def test_the_ignore_rules_for_build_outputs_are_anchored_at_the_root():
    """``build/`` or ``dist/`` unanchored also hides any package or fixture folder of that name."""
    rules = (ROOT / ".gitignore").read_text().split()
    for name in ("build/", "dist/"):
        assert name not in rules, f".gitignore: {name} hides every folder of that name; use /{name}"
