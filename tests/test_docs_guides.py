"""The guides' scripts run as the pages show them, and the examples gallery lists every example."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def test_the_save_load_export_guide_runs(capsys):
    runpy.run_path(str(DOCS / "guides" / "save_load_export.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "greedy returns" in out and "recorded" in out and "TorchScript metadata" in out
    included = re.findall(
        r'--8<-- "([\w./]+\.py)"', (DOCS / "guides" / "saving-and-exporting.md").read_text()
    )
    assert included == ["docs/guides/save_load_export.py"]


def test_the_examples_page_lists_every_example():
    page = (DOCS / "examples.md").read_text()
    listed = set(re.findall(r"\(repo:(examples/[\w/.]+)\)", page))
    scripts = {str(p.relative_to(ROOT)) for p in (ROOT / "examples").glob("*.py")}
    assert scripts <= listed, sorted(scripts - listed)
    assert all((ROOT / path).is_file() for path in listed)
