"""The benchmarks pages, rendered from ``benchmarks/results/`` at build time (``docs/hooks.py``).

Each results table (``NAME.md``) is sorted into one of three places:

- the current results (``<!-- benchmark-current -->``, the benchmarks page): the newest file
  of each topic (``topic``: offline, recurrent, acting, ...) first, a short table and its
  figure side by side, links to the full files and to the topic's older current files (so
  the page keeps its length as results are added);
- the archive (``<!-- benchmark-archive -->``): files measured on dqnlib 0.1.0 (the
  ``dqnlib`` version in ``NAME_machine.json``, or the file's own "dqnlib 0.1.0"), on the old
  ``dqnlib/Pick-v0`` arm only, or superseded by a later file (``SUPERSEDED``), in full;
- the checks against earlier commits (``<!-- benchmark-checks -->``, also on the archive
  page): ``baseline_commit-*`` and ``bitwise-*``, dqnlib against its own past, in full.

The short table of a suite's results is built from its ``NAME_summary.csv`` (median, paired
ratio, and for a contender that did not run, its status and reason); of any other file it is
the file's first table. A file's date is that of its last commit (``git log``), else its
machine file's ``time_utc``.
"""

from __future__ import annotations

import csv
import json
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PUBLISHED = "benchmark-results"
CHECKS = ("baseline_commit-", "bitwise-")
SUPERSEDED = {
    "quick-acting-quiet-blas-default.md": "quick-acting.md (the same command on the "
    "feature-major code, with the config's CPU settings applied)",
}
ROWS = 3  # rows of a short table; the rest are in the full file
TOPICS_SHOWN = 8  # the newest topics with a table and figure; older ones a line each
ENV_ID = re.compile(r"(?<![\w/])((?:MinAtar/|ALE/|dqnlib/)?[A-Z][A-Za-z]+-v\d+)\b")
# a file that names no env id: the env its words name (the first found)
ENV_NAMES = {
    "CartPole": "CartPole-v1",
    "SpaceInvaders": "MinAtar/SpaceInvaders-v1",
    "MuJoCo picking": "dqnlib/Pick-v1",
    "4-256-256 MLP": "CartPole-v1's shapes (4 inputs, 2 actions)",
}
MARKERS = {
    "current": "<!-- benchmark-current -->",
    "archive": "<!-- benchmark-archive -->",
    "checks": "<!-- benchmark-checks -->",
}


@dataclass(frozen=True)
class Result:
    """One results table and what the pages say of it."""

    path: Path
    date: str
    title: str
    envs: tuple[str, ...]
    place: str  # "current", "archive" or "checks"
    why: str  # why it is archived ("" for a current one)


def _git_date(path: Path) -> str:
    try:
        out = subprocess.run(
            ["git", "log", "-1", "--format=%cs", "--", str(path.relative_to(ROOT))],
            cwd=ROOT, capture_output=True, text=True, timeout=30, check=False,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip()


def _machine(path: Path) -> dict:
    machine = path.with_name(f"{path.stem}_machine.json")
    return json.loads(machine.read_text()) if machine.is_file() else {}


def _version(path: Path, text: str) -> str:
    version = (_machine(path).get("packages") or {}).get("dqnlib")
    if version:
        return version
    match = re.search(r"dqnlib (\d+\.\d+\.\d+)", text)
    return match.group(1) if match else ""


def _envs(text: str) -> tuple[str, ...]:
    """The envs a file measures: those its title names, else the env ids it gives."""
    title = text.split("\n", 1)[0]
    found = [env for name, env in ENV_NAMES.items() if name in title][:1] or ENV_ID.findall(text)
    if not found:
        found = [env for name, env in ENV_NAMES.items() if name in text][:1]
    return tuple(dict.fromkeys(found))


def _title(text: str, path: Path) -> str:
    heading = next((line for line in text.split("\n") if line.startswith("#")), path.stem)
    return heading.lstrip("#").strip()


def _place(path: Path, text: str) -> tuple[str, str]:
    if path.name.startswith(CHECKS):
        return "checks", "a check against an earlier commit"
    if _version(path, text) == "0.1.0":
        return "archive", "measured on dqnlib 0.1.0"
    if "Pick-v0" in text and "Pick-v1" not in text:
        return "archive", "measured on the old `dqnlib/Pick-v0` arm"
    if path.name in SUPERSEDED:
        return "archive", f"superseded by {SUPERSEDED[path.name]}"
    return "current", ""


def results() -> list[Result]:
    """Every results table, newest first (then by name)."""
    found = []
    for path in sorted(RESULTS.glob("*.md")) if RESULTS.is_dir() else []:
        text = path.read_text()
        date = _git_date(path) or str(_machine(path).get("time_utc", ""))[:10]
        place, why = _place(path, text)
        found.append(Result(path, date, _title(text, path), _envs(text), place, why))
    found.sort(key=lambda result: result.path.name)
    return sorted(found, key=lambda result: result.date, reverse=True)


def topic(path: Path) -> str:
    """A results file's topic: the first word of its name, a suite's prefix aside
    (``offline_cartpole_weak.md``: offline; ``quick-acting_recurrent_w64.md``: acting)."""
    suite, sep, rest = path.stem.partition("-")
    stem = rest if sep and suite in ("quick", "full") else path.stem
    return re.split(r"[_-]", stem, maxsplit=1)[0]


def by_topic(current: list[Result]) -> list[tuple[Result, list[Result]]]:
    """Each topic's newest result with the topic's others (``current`` is newest first)."""
    groups: dict[str, list[Result]] = {}
    for result in current:
        groups.setdefault(topic(result.path), []).append(result)
    return [(members[0], members[1:]) for members in groups.values()]


def listed_entry(result: Result, others: list[Result] = ()) -> str:
    """An older topic's current results as one line of links."""
    files = [result, *others]
    links = ", ".join(
        f"[{r.title}](repo:{r.path.relative_to(ROOT).as_posix()}) ({r.date})" for r in files
    )
    return f"- {links}"


def figures_of(result: Result, tables: list[Path], figures: list[Path], owner) -> list[Path]:
    return [png for png in figures if owner(png, tables) == result.path]


def _summary_table(summary: Path, short) -> str:
    with summary.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    notes = any(row["status"] != "ok" for row in rows[:ROWS])  # a note column only for those
    lines = [
        "| comparison | contender | median | ratio (paired) |" + " note |" * notes,
        "|---|---|---|---|" + "---|" * notes,
    ]
    for row in rows[:ROWS]:
        note = "" if row["status"] == "ok" else f"{row['status']}: {row['reason']}"
        median = f"{short(row['median'])} {row['unit']}" if row["median"] else ""
        cells = [row["comparison"], f"`{row['contender']}`", median, short(row["paired_ratio"])]
        lines.append("| " + " | ".join(cells + [note.replace("|", "/")] * notes) + " |")
    return "\n".join(lines) + _more(len(rows) - ROWS)


def _more(left: int) -> str:
    rows = "row" if left == 1 else "rows"
    return f"\n\n*{left} more {rows} in the full file.*" if left > 0 else ""


def _first_section(text: str) -> str:
    """The text from the heading above the file's first table to the next heading."""
    lines = text.split("\n")
    start = next((i for i, line in enumerate(lines) if line.startswith("|")), 0)
    top = max((i for i in range(start) if lines[i].startswith("#")), default=0)
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("#")), len(lines))
    return "\n".join(lines[top:end])


def _first_table(text: str) -> str:
    lines = text.split("\n")
    start = next((i for i, line in enumerate(lines) if line.startswith("|")), None)
    if start is None:
        return "*No table in this file: see the full file.*"
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    table = lines[start:end]
    return "\n".join(table[: ROWS + 2]) + _more(len(table) - 2 - ROWS)


def _links(result: Result, every: bool = True) -> str:
    """Links to the result's files (``every=False``: its table and its summary only)."""
    files = [p for p in sorted(RESULTS.glob(f"{result.path.stem}[._]*")) if p.suffix != ".png"]
    if not every:
        files = [p for p in files if p == result.path or p.name.endswith("_summary.csv")]
    return ", ".join(f"[`{p.name}`](repo:{p.relative_to(ROOT).as_posix()})" for p in files)


def newest_first(pngs: list[Path], result: Result | None = None) -> list[Path]:
    """Figures by the date of their last commit, the newest first (then by name); for a
    ``result``, those whose names share most words with its first env and its title first
    (``family_cartpole_curves.png`` for a table of CartPole-v1), and above all one that the
    section of its first table names."""
    by_date = sorted(sorted(pngs), key=_git_date, reverse=True)
    if result is None:
        return by_date
    env = result.envs[0].split("/")[-1].split("-v")[0] if result.envs else ""
    words = set(re.findall(r"[a-z]+|\d+", result.title.lower().replace("-", "")))
    words |= {"".join(pair) for pair in re.findall(r"(\d+) ([a-z]+)", result.title.lower())}

    named = _first_section(result.path.read_text())

    def shared(png: Path) -> int:
        stem = set(png.stem.lower().split("_"))
        env_named = bool(env and env.lower() in png.stem.replace("_", ""))
        return 10 * (png.name in named) + 2 * env_named + len(stem & words)

    return sorted(by_date, key=shared, reverse=True)


def _figure(png: Path) -> str:
    return f"![{png.stem}]({PUBLISHED}/{png.name})\n\n*`{png.name}`*"


def _envs_text(result: Result) -> str:
    return ", ".join(f"`{env}`" for env in result.envs) if result.envs else "none (the parts alone)"


def current_entry(
    result: Result, pngs: list[Path], short, readable, others: list[Result] = ()
) -> str:
    """A current result: its heading, env and date, a short table beside its first figure,
    and links to the ``others`` of its topic."""
    summary = result.path.with_name(f"{result.path.stem}_summary.csv")
    has_suite = summary.is_file() and "status" in summary.read_text().split("\n", 1)[0]
    table = _summary_table(summary, short) if has_suite else _first_table(result.path.read_text())
    table = readable(table)
    pngs = newest_first(pngs, result)
    more = f", {len(pngs) - 1} more figures there" if len(pngs) > 1 else ""
    head = (
        f"### {result.title}\n\n*{result.date}; env: {_envs_text(result)}; full results: "
        f"{_links(result, every=False)} and the other files of "
        f"[`benchmarks/results/`](repo:benchmarks/results){more}.*\n"
    )
    if others:
        listed = ", ".join(
            f"[{o.title}](repo:{o.path.relative_to(ROOT).as_posix()}) ({o.date})" for o in others
        )
        head += f"\n*Also current in this topic: {listed}.*\n"
    if not pngs:
        return f"{head}\n{table}\n"
    return (
        f'{head}\n<div class="result-pair" markdown>\n<div class="result-table" markdown>\n\n'
        f'{table}\n\n</div>\n<div class="result-figure" markdown>\n\n{_figure(pngs[0])}\n\n'
        "</div>\n</div>\n"
    )


def full_entry(result: Result, pngs: list[Path], body: str) -> str:
    """An archived result: its heading, why it is archived, the whole file and its figures."""
    figures = "\n\n".join(_figure(png) for png in newest_first(pngs))
    return (
        f"### {result.title}\n\n*{result.date}; env: {_envs_text(result)}; {result.why}; "
        f"files: {_links(result)}.*\n\n{body}\n\n{figures}\n"
    )
