"""mkdocs hooks: put measured results into the pages when the site is built.

- ``<!-- benchmark-results -->``: every ``benchmarks/results/*.md`` table is inlined there and
  every ``*.png`` beside it is published under ``benchmark-results/``.
- ``<!-- experiment-table: NAME -->``: ``docs/experiments/NAME_summary.csv`` (written by
  ``examples/thesis/``) as a markdown table.

So the pages follow whatever the benchmark and experiment commands last wrote.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

from mkdocs.structure.files import File, Files

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
EXPERIMENTS = Path(__file__).resolve().parent / "experiments"
MARKER = "<!-- benchmark-results -->"
TABLE = re.compile(r"<!-- experiment-table: (\w+) -->")
PUBLISHED = "benchmark-results"


def _tables() -> list[Path]:
    return sorted(RESULTS.glob("*.md")) if RESULTS.is_dir() else []


def _figures() -> list[Path]:
    return sorted(RESULTS.glob("*.png")) if RESULTS.is_dir() else []


def _demote(markdown: str) -> str:
    """Push every heading three levels down (below the page's ``###`` per file), code untouched."""
    lines, in_code = [], False
    for line in markdown.split("\n"):
        in_code ^= line.startswith("```")
        lines.append("###" + line if line.startswith("#") and not in_code else line)
    return "\n".join(lines)


def on_files(files: Files, config) -> Files:
    """Publish the result figures beside the pages."""
    for png in _figures():
        files.append(File.generated(config, f"{PUBLISHED}/{png.name}", abs_src_path=str(png)))
    return files


def experiment_table(name: str) -> str:
    """``NAME_summary.csv`` as a markdown table (numbers to 3 significant digits)."""
    path = EXPERIMENTS / f"{name}_summary.csv"
    if not path.is_file():
        return f"*No results yet: run the command above to write `{path.name}`.*"
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(_short(cell) for cell in row) + " |" for row in rows[1:]]
    return "\n".join(lines)


def _short(cell: str) -> str:
    """A number to 3 significant digits, counts of 1,000 and more in full (13,150 env steps,
    not 1.31e+04); anything else as it is."""
    if cell in ("True", "False"):
        return cell
    try:
        value = float(cell)
    except ValueError:
        return cell
    return f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.3g}"


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Replace the markers with result tables and figures (or say none exist yet)."""
    markdown = TABLE.sub(lambda match: experiment_table(match.group(1)), markdown)
    if MARKER not in markdown:
        return markdown
    parts = []
    for table in _tables():
        parts.append(f"### `{table.name}`\n\n{_demote(table.read_text()).strip()}\n")
    for png in _figures():
        parts.append(f"![{png.stem}]({PUBLISHED}/{png.name})\n")
    if not parts:
        parts.append(
            "!!! note\n    No results are committed yet: `benchmarks/results/` holds no `.md` "
            "table. Run the commands above; the page picks them up on the next build.\n"
        )
    return markdown.replace(MARKER, "\n".join(parts))
