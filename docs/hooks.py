"""mkdocs hooks: put measured results into the pages when the site is built.

- ``<!-- benchmark-current -->``, ``<!-- benchmark-archive -->``, ``<!-- benchmark-checks -->``:
  the ``benchmarks/results/*.md`` tables sorted into the current results, the archive and the
  checks against earlier commits (``docs/benchmark_pages.py``); every ``*.png`` of
  ``benchmarks/results/`` is published under ``benchmark-results/``.
- ``<!-- experiment-table: NAME -->``: ``docs/experiments/NAME_summary.csv`` (written by
  ``examples/thesis/``) as a markdown table.
- ``{{ FILE | ROW | COLUMN }}`` or ``{{ FILE | ROW | COLUMN | FORMAT }}``: one measured figure,
  read from a committed results file (see ``figure``). A marker that names no cell fails the
  build, so a page cannot quote a figure its results file does not hold.
- ``<!-- preset-tables -->``: a table per env of every preset that fits it, rendered from the
  preset files (``docs/preset_tables.py``).
- ``<!-- config-tables -->``: a parameter table per config section (key, type, default,
  constraint, doc), rendered from the field declarations (``docs/config_tables.py``);
  ``<!-- config-table: SECTION -->`` one section's.
- ``<!-- registry-table -->``: the registry's kinds, factory calls and built-in names
  (``docs/registry_tables.py``).
- ``[text](repo:PATH)``: a link to ``PATH`` in the repository (``repo_url``), for files that
  are not on the site; a path that does not exist fails the build.

Changes to the built HTML: inline code naming an object of the API reference links to it
(``docs/api_links.py``), every image that is not already a link becomes a link to its
full-size file (click to enlarge), and the bundled Mermaid script is loaded only on the pages
that draw a diagram.

So the pages follow whatever the benchmark and experiment commands last wrote.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import re
import statistics
import sys
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files
from mkdocs.utils import get_relative_url

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
EXPERIMENTS = Path(__file__).resolve().parent / "experiments"
TABLE = re.compile(r"<!-- experiment-table: (\w+)(?: env=([\w/.-]+))? -->")
PUBLISHED = "benchmark-results"
FIGURE = re.compile(r"\{\{([^{}|]+)\|([^{}|]*)\|([^{}|]*)(?:\|([^{}|]*))?\}\}")
REPO_LINK = re.compile(r"\]\(repo:([^)\s#]+)(#[^)\s]*)?\)")
BRANCH = "main"
PRESETS = "<!-- preset-tables -->"
CONFIG_TABLES = "<!-- config-tables -->"
REGISTRY_TABLE = "<!-- registry-table -->"
CONFIG_TABLE = re.compile(r"<!-- config-table: ([\w.\[\]]+) -->")


def _docs_module(name: str):
    """``docs/NAME.py`` (loaded by path, again only when the file changed: hooks are not a
    package, and ``mkdocs serve`` rebuilds in the same process)."""
    path = ROOT / "docs" / f"{name}.py"
    key = f"dqnlib_docs_{name}_{path.stat().st_mtime_ns}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module  # a dataclass looks its module up there
        spec.loader.exec_module(module)
    return sys.modules[key]


def _preset_tables() -> str:
    """``docs/preset_tables.py``'s ``render()``."""
    return _docs_module("preset_tables").render()


def _config_tables(markdown: str) -> str:
    """The config markers replaced by ``docs/config_tables.py``'s tables."""
    if CONFIG_TABLES not in markdown and not CONFIG_TABLE.search(markdown):
        return markdown
    module = _docs_module("config_tables")
    try:
        markdown = CONFIG_TABLE.sub(lambda match: module.render(match.group(1)), markdown)
    except KeyError as error:
        raise PluginError(f"config-table: no config section {error}") from None
    return markdown.replace(CONFIG_TABLES, module.render())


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


def experiment_table(name: str, env: str | None = None) -> str:
    """``NAME_summary.csv`` as a markdown table (numbers to 3 significant digits), with an
    ``env`` column after the first: each condition's env from the runs of ``NAME_runs.csv``
    (``NAME`` without ``_iqm``), or ``env`` where the experiment has no runs file."""
    path = EXPERIMENTS / f"{name}_summary.csv"
    if not path.is_file():
        return f"*No results yet: run the command above to write `{path.name}`.*"
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    envs = _envs(EXPERIMENTS / f"{name.removesuffix('_iqm')}_runs.csv")
    rows = [[rows[0][0], "env", *rows[0][1:]]] + [
        [row[0], envs.get(row[0]) or env or _no_env(name), *row[1:]] for row in rows[1:]
    ]
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(_short(cell) for cell in row) + " |" for row in rows[1:]]
    return "\n".join(lines)


def _envs(runs: Path) -> dict[str, str]:
    """Each condition's env (the first part of its runs' ``run`` paths), when one file says."""
    if not runs.is_file():
        return {}
    with runs.open(newline="") as handle:
        found: dict[str, set[str]] = {}
        for row in csv.DictReader(handle):
            found.setdefault(row["condition"], set()).add(row["run"].split("/")[0])
    return {condition: ", ".join(sorted(envs)) for condition, envs in found.items()}


def _no_env(name: str) -> str:
    raise FigureError(f"{name}: no runs file names its env; write experiment-table: {name} env=ENV")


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


class FigureError(ValueError):
    """A figure marker that names no single cell of an existing results file."""


def _source(name: str) -> Path:
    """A results file: a path from the repository root, or a bare name found in
    ``benchmarks/results/`` or ``docs/experiments/``."""
    found = [ROOT / name] if "/" in name else [RESULTS / name, EXPERIMENTS / name]
    found = [path for path in found if path.is_file()]
    if len(found) != 1:
        raise FigureError(f"no single results file {name!r}")
    return found[0]


def _clean(cell: str) -> str:
    return cell.strip().replace("`", "").replace("**", "")


def _one(matches: list, what: str) -> str:
    if len(matches) != 1:
        raise FigureError(f"{what}: {len(matches)} cells match, not one")
    return matches[0]


def _table_cell(tables: list[list[list[str]]], keys: list[str], column: str, what: str) -> str:
    """The cell under ``column`` of the one row whose first cells are ``keys``."""
    matches = [
        row[table[0].index(column)]
        for table in tables
        if column in table[0]
        for row in table[1:]
        if row[: len(keys)] == keys and len(row) == len(table[0])
    ]
    return _one(matches, what)


def _md_tables(text: str) -> list[list[list[str]]]:
    """The pipe tables of a markdown file, each as rows of cleaned cells (header first)."""
    tables: list[list[list[str]]] = []
    block: list[str] = []
    for line in [*text.split("\n"), ""]:
        if line.startswith("|"):
            block.append(line)
            continue
        if len(block) > 1 and set(block[1]) <= set("|-: "):
            rows = [[_clean(c) for c in b.strip().strip("|").split("|")] for b in block]
            tables.append([rows[0], *rows[2:]])
        block = []
    return tables


def _cell(path: Path, keys: list[str], column: str) -> str | float | int:
    what = f"{path.name} | {'/'.join(keys)} | {column}"
    if path.suffix == ".json":
        value = json.loads(path.read_text())
        for key in keys + ([column] if column else []):
            try:
                value = value[int(key) if isinstance(value, list) else key]
            except (KeyError, IndexError, ValueError, TypeError):
                raise FigureError(f"{what}: no key {key!r}") from None
        return value
    if path.suffix == ".csv":
        with path.open(newline="") as handle:
            return _table_cell([list(csv.reader(handle))], keys, column, what)
    if path.suffix == ".md":
        return _table_cell(_md_tables(path.read_text()), keys, column, what)
    raise FigureError(f"{path.name}: figures come from .csv, .md or .json files")


def figure(name: str, row: str, column: str, fmt: str = "") -> str:
    """One figure of a results file, as text.

    ``row`` selects the one table row whose first cells are its ``/``-separated values (in a
    ``.csv`` or in any pipe table of a ``.md`` file) and ``column`` names the header of the
    cell; in a ``.json`` file ``row/column`` is a key path. ``fmt`` is a Python format spec
    (``.2f``, ``,.0f``), optionally after ``K/`` (K divided by the value: ``1e6/.0f`` turns
    calls per second into microseconds per call) or ``K*`` (the value times K). Without one,
    numbers get 3 significant digits and table text stays as it is.

    Counts (``.csv`` files): ``rows`` is how many rows start with ``row``'s cells (``column``
    unused), ``count=V`` how many of them hold ``V`` under ``column`` (numbers compared as
    numbers; ``count=`` counts empty cells), ``count<V`` / ``count>V`` how many hold a number
    below / above ``V``. ``min``, ``max``, ``median``, ``q1`` and ``q3`` (the quartiles, as
    numpy's default percentile; optionally ``median:SPEC``) take that statistic of the
    numbers under ``column`` of the rows starting with ``row``'s cells.
    """
    keys = [_clean(key) for key in row.split("/")] if row.strip() else []
    path = _source(name.strip())
    if fmt.strip().startswith(("count", "rows")):
        return str(_count(path, keys, column.strip(), fmt.strip()))
    aggregate, _, rest = fmt.strip().partition(":")
    if aggregate in AGGREGATES:
        cell, fmt = _aggregate(path, keys, column.strip(), aggregate), rest
        if not fmt.strip():
            return _short(str(cell))
    else:
        cell = _cell(path, keys, column.strip())
    if not fmt.strip():
        return str(cell) if path.suffix == ".md" else _short(str(cell))
    scale, op, spec = re.fullmatch(r"(?:([0-9.e+-]+)([/*]))?(.*)", fmt.strip()).groups()
    try:
        value = float(str(cell).replace(",", ""))
    except ValueError:
        raise FigureError(f"{name} | {row} | {column}: {cell!r} is not a number") from None
    if op:
        value = float(scale) / value if op == "/" else float(scale) * value
    return format(value, spec)


AGGREGATES = {
    "min": min,
    "max": max,
    "median": statistics.median,
    "q1": lambda xs: statistics.quantiles(xs, n=4, method="inclusive")[0],
    "q3": lambda xs: statistics.quantiles(xs, n=4, method="inclusive")[2],
}


def _rows(path: Path, keys: list[str], what: str) -> tuple[list[str], list[list[str]]]:
    """A ``.csv`` file's header and its rows whose first cells are ``keys``."""
    if path.suffix != ".csv":
        raise FigureError(f"{what}: counts and statistics come from .csv files")
    with path.open(newline="") as handle:
        header, *rows = list(csv.reader(handle))
    rows = [r for r in rows if [_clean(c) for c in r[: len(keys)]] == keys]
    if not rows:
        raise FigureError(f"{what}: no row starts with those cells")
    return header, rows


def _aggregate(path: Path, keys: list[str], column: str, name: str) -> float:
    what = f"{path.name} | {'/'.join(keys)} | {column} | {name}"
    header, rows = _rows(path, keys, what)
    if column not in header:
        raise FigureError(f"{what}: no column {column!r}")
    cells = [r[header.index(column)] for r in rows if r[header.index(column)].strip()]
    try:
        return AGGREGATES[name]([float(cell) for cell in cells])
    except (ValueError, statistics.StatisticsError):
        raise FigureError(f"{what}: not numbers, or none") from None


def _count(path: Path, keys: list[str], column: str, fmt: str) -> int:
    """How many rows starting with ``keys`` there are, or hold what ``fmt`` asks under
    ``column`` (``figure``'s counts)."""
    what = f"{path.name} | {'/'.join(keys)} | {column} | {fmt}"
    header, rows = _rows(path, keys, what)
    if fmt == "rows":
        return len(rows)
    if column not in header:
        raise FigureError(f"{what}: no column {column!r}")
    if len(fmt) < 6:
        raise FigureError(f"{what}: a count is count=V, count<V or count>V")
    op, target = fmt[5], fmt[6:]
    cells = [r[header.index(column)] for r in rows]
    if op == "=" and not target:
        return sum(not c.strip() for c in cells)
    try:
        value = float(target)
        numbers = [float(c) for c in cells if c.strip()]
    except ValueError:
        if op != "=":
            raise FigureError(f"{what}: {target!r} is not a number") from None
        return sum(c == target for c in cells)
    compare = {"=": value.__eq__, "<": value.__gt__, ">": value.__lt__}.get(op)
    if compare is None:
        raise FigureError(f"{what}: a count is count=V, count<V or count>V")
    return sum(compare(number) for number in numbers)


FENCE = re.compile(r"^ *```.*?^ *```", re.MULTILINE | re.DOTALL)


def _figures_in(markdown: str) -> str:
    """Every marker outside code blocks replaced by its figure (a block may show a marker)."""

    def fill(text: str) -> str:
        return FIGURE.sub(lambda match: figure(*(group or "" for group in match.groups())), text)

    out, last = [], 0
    for block in FENCE.finditer(markdown):
        out += [fill(markdown[last : block.start()]), block.group(0)]
        last = block.end()
    return "".join([*out, fill(markdown[last:])])


def _repo_links(markdown: str, repo_url: str | None) -> str:
    """``](repo:PATH)`` to the file's page in the repository, checking that it exists."""

    def link(match: re.Match) -> str:
        path, anchor = match.group(1), match.group(2) or ""
        if not repo_url or not (ROOT / path).exists():
            raise FigureError(f"repo link {path!r}: no such file, or no repo_url")
        kind = "tree" if (ROOT / path).is_dir() else "blob"
        return f"]({repo_url.rstrip('/')}/{kind}/{BRANCH}/{path}{anchor})"

    return REPO_LINK.sub(link, markdown)


def _owner(png: Path, tables: list[Path]) -> Path | None:
    """The results table a figure belongs to: the one whose name is the longest prefix of the
    figure's (``cartpole_solve_curves.png`` -> ``cartpole_solve.md``)."""
    prefixes = [t for t in tables if png.stem == t.stem or png.stem.startswith(t.stem + "_")]
    return max(prefixes, key=lambda t: len(t.stem), default=None)


SCIENTIFIC = re.compile(r"(?<![\w.])(\d(?:\.\d+)?e[+-]\d+)(?![\w.])")


def _readable(markdown: str) -> str:
    """Table cells in scientific notation as plain numbers (13,150, not 1.315e+04)."""

    def plain(match: re.Match) -> str:
        value = float(match.group(1))
        if abs(value) >= 1000:
            return f"{value:,.0f}"
        return f"{value:.3g}" if abs(value) >= 0.01 else match.group(1)

    return "\n".join(
        SCIENTIFIC.sub(plain, line) if line.startswith("|") else line
        for line in markdown.split("\n")
    )


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Replace the markers with result tables and figures (or say none exist yet)."""
    try:
        markdown = _figures_in(markdown)
    except FigureError as error:
        raise PluginError(f"{page.file.src_path}: {error}") from None
    markdown = TABLE.sub(lambda match: experiment_table(*match.groups()), markdown)
    if PRESETS in markdown:
        markdown = markdown.replace(PRESETS, _preset_tables())
    markdown = _config_tables(markdown)
    if REGISTRY_TABLE in markdown:
        markdown = markdown.replace(REGISTRY_TABLE, _docs_module("registry_tables").render())
    try:  # after the generated parts, which link files of the repository too
        return _repo_links(_benchmark_pages(markdown), config.get("repo_url"))
    except FigureError as error:
        raise PluginError(f"{page.file.src_path}: {error}") from None


def _benchmark_pages(markdown: str) -> str:
    """The current results, the archive and the checks (``docs/benchmark_pages.py``)."""
    pages = _docs_module("benchmark_pages")
    wanted = {place: marker for place, marker in pages.MARKERS.items() if marker in markdown}
    if not wanted:
        return markdown
    tables, figures = _tables(), _figures()
    for place, marker in wanted.items():
        parts = []
        placed = [result for result in pages.results() if result.place == place]
        others = {}
        if place == "current":  # a topic's newest file, its others linked from it
            others = dict(pages.by_topic(placed))
            placed = list(others)
        for index, result in enumerate(placed):
            pngs = [png for png in figures if _owner(png, tables) == result.path]
            if place == "current" and index >= pages.TOPICS_SHOWN:
                if index == pages.TOPICS_SHOWN:
                    parts.append(
                        "### Older topics\n\nTheir newest current results, in full in the files:\n"
                    )
                parts.append(pages.listed_entry(result, others[result]))
            elif place == "current":
                parts.append(pages.current_entry(result, pngs, _short, _readable, others[result]))
            else:
                body = result.path.read_text().partition("\n")[2]  # below its title
                parts.append(pages.full_entry(result, pngs, _readable(_demote(body)).strip()))
        if not parts:
            parts.append("*No results of this kind are committed.*\n")
        markdown = markdown.replace(marker, "\n".join(parts))
    return markdown


IMAGE = re.compile(r"(<a\b[^>]*>\s*)?(<img\b[^>]*?\ssrc=\"([^\"]+)\"[^>]*>)")
MERMAID_SCRIPTS = ("javascripts/mermaid.tiny.js", "javascripts/mermaid-init.js")


def _enlargeable(html: str) -> str:
    """Each image not already inside a link wrapped in a link to its own file."""

    def wrap(match: re.Match) -> str:
        if match.group(1):
            return match.group(0)
        return (
            f'<a class="figure-link" href="{match.group(3)}" title="Full size">{match.group(2)}</a>'
        )

    return IMAGE.sub(wrap, html)


_API_NAMES: dict[str, str] = {}


def on_page_content(html: str, page, config, files) -> str:
    """Images link to their full-size files; outside the API pages, inline code that names an
    object the API reference renders links to it (``docs/api_links.py``)."""
    html = _enlargeable(html)
    if page.file.src_uri.startswith("api/"):
        return html
    module = _docs_module("api_links")
    if not _API_NAMES:
        _API_NAMES.update(module.index())
    return module.link(html, _API_NAMES)


def on_post_page(output: str, page, config) -> str:
    """The bundled Mermaid (2.5 MB) only where a diagram is drawn."""
    if 'class="mermaid"' not in output:
        return output
    tags = "".join(
        f'<script src="{get_relative_url(script, page.url)}"></script>'
        for script in MERMAID_SCRIPTS
    )
    return output.replace("</body>", tags + "</body>", 1)
