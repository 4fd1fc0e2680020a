"""The docs say what the code and the committed results say (no site build needed).

Measured figures: on every docs page, in its prose (outside code blocks, inline code, figure
markers ``{{ FILE | ROW | COLUMN [| FORMAT] }}``, comments, link targets, HTML tags and math),
a measured-looking number is a decimal (0.93), a percentage (94 %), a multiplier (2.1x), a
time (82 us, 2.5 ms, 24 s) or a count (24,513, 500, 7 of 10). Each must come from a marker,
or stand in ``docs/figures_allowlist.yml`` under its page with why it may be typed by hand
(a citation, a constant, a setting, history, or a figure still to be templated).
"""

from __future__ import annotations

import functools
import importlib.util
import re
import shlex
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))
ALLOWLIST = DOCS / "figures_allowlist.yml"
REASONS = ("citation", "constant", "setting", "history")  # a measured figure: a marker
HEADING = re.compile(r"(#{1,6}) (.*)")
MEASURED = re.compile(
    r"(?<![\w.])(?:"
    r"\d[\d,]*(?:\.\d+)?\s?%"  # a percentage
    r"|\d+(?:\.\d+)?x\b"  # a multiplier
    r"|\d[\d,]*(?:\.\d+)?\s?(?:us|µs|ms|s|seconds?|microseconds?|milliseconds?|min|minutes?"
    r"|h|hours?)\b"  # a time
    r"|\d+\.\d+(?!\.?\d)"  # a decimal, not a version such as 0.2.0
    r"|\d+ of \d+\b"  # a count of a total
    r"|\d{1,3}(?:,\d{3})+(?![\d,])"  # a count with thousands separators
    r"|\d{3,}(?![\d,.]\d|\w)"  # a count of three digits or more
    r")"
)
NOT_PROSE = [
    re.compile(r"`[^`]*`"),  # inline code: commands and settings
    re.compile(r"<!--.*?-->", re.DOTALL),
    re.compile(r"\]\([^)]*\)"),  # link targets
    re.compile(r"<[^>]+>"),
    re.compile(r"\$[^$]+\$"),  # math
    re.compile(r"\\\(.*?\\\)"),
]


def _hooks() -> ModuleType:
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    return hooks


HOOKS = _hooks()


def _sections(text: str) -> Iterator[tuple[str, list[str]]]:
    """(heading, prose lines) of a page; code blocks and snippet includes left out."""
    heading, body, in_code = "", [], False
    for line in text.split("\n"):
        if line.lstrip().startswith("```"):
            in_code = not in_code
            continue
        if in_code or line.lstrip().startswith("--8<--"):
            continue
        match = HEADING.fullmatch(line)
        if match:
            yield heading, body
            heading, body = match.group(2), []
        else:
            body.append(line)
    yield heading, body


def unmarked_figures(text: str) -> list[tuple[str, str]]:
    """(heading, number) of every measured-looking number in the prose of ``text`` that no
    marker renders."""
    found = []
    for heading, body in _sections(text):
        prose = "\n".join([heading, *body])
        prose = HOOKS.FIGURE.sub(" FIGURE ", prose)
        for pattern in NOT_PROSE:
            prose = pattern.sub(" ", prose)
        found += [(heading, re.sub(r"\s+", " ", n)) for n in MEASURED.findall(prose)]
    return found


@functools.cache
def _allowlist() -> dict[str, dict[str, list[str]]]:
    return (
        yaml.load(ALLOWLIST.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)) or {}
    )


def _allowed(page: Path) -> set[str]:
    entry = _allowlist().get(page.relative_to(DOCS).as_posix()) or {}
    return {str(number) for numbers in entry.values() for number in numbers}


def hand_typed(page: Path, text: str | None = None) -> list[tuple[str, str]]:
    """The page's unmarked figures that its allowlist entry does not name."""
    allowed = _allowed(page)
    found = unmarked_figures(page.read_text() if text is None else text)
    return [(heading, number) for heading, number in found if number not in allowed]


def test_the_detector_flags_every_unmarked_figure_outside_code() -> None:
    page = (
        "# Page\n\nIt ran 2.5x faster.\n\n## Results\n\nThe update took 2.5 ms, 94 % of "
        "the floor, in 0.93 of the time (`lr=0.01`, dqnlib 0.2.0, seed 3).\n\n"
        "```text\n1.5 ms\n```\n\n## Setup\n\nSo {{ a.csv | r | c }}x, but 3.1 s and 7 %; "
        "7 of 10 seeds, stopped at 24,599 steps, scored 500 <!-- 12.5 ms --> [a](b_1.5.md).\n"
    )
    assert unmarked_figures(page) == [
        ("Page", "2.5x"),
        ("Results", "2.5 ms"),
        ("Results", "94 %"),
        ("Results", "0.93"),
        ("Setup", "3.1 s"),
        ("Setup", "7 %"),
        ("Setup", "7 of 10"),
        ("Setup", "24,599"),
        ("Setup", "500"),
    ]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(DOCS)))
def test_no_hand_typed_measured_figure(page: Path) -> None:
    """Every figure of every page is a marker or allowlisted (a planted one fails: below)."""
    assert hand_typed(page) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(DOCS)))
def test_a_planted_figure_fails_on_any_page(page: Path) -> None:
    """The test of the test: a hand-typed figure added to any page's prose is caught."""
    for planted in ("It took 37.25 ms.", "It scored 94.5 % of 1,234,567 steps."):
        found = hand_typed(page, page.read_text() + f"\n\n{planted}\n")
        assert found and found[-1][1] in planted, (page, planted, found[-3:])


def test_the_allowlist_names_pages_reasons_and_figures_that_exist() -> None:
    """No stale entry: each listed figure is still on its page, under one known reason."""
    stale = []
    for name, entry in _allowlist().items():
        page = DOCS / name
        assert page.is_file(), name
        assert set(entry) <= set(REASONS), (name, set(entry) - set(REASONS))
        numbers = [str(n) for values in entry.values() for n in values]
        assert len(numbers) == len(set(numbers)), f"{name}: a figure listed twice"
        found = {number for _, number in unmarked_figures(page.read_text())}
        stale += [f"{name}: {n}" for n in numbers if n not in found]
    assert not stale, "no longer on the page (remove from docs/figures_allowlist.yml):\n" + (
        "\n".join(stale)
    )


def _markers() -> list[tuple[Path, tuple[str, ...]]]:
    return [
        (page, tuple(group or "" for group in match.groups()))
        for page in PAGES
        for match in HOOKS.FIGURE.finditer(HOOKS.FENCE.sub("", page.read_text()))
    ]


def test_every_figure_marker_names_one_cell_of_a_committed_results_file() -> None:
    markers = _markers()
    assert len(markers) > 50  # benchmarks, picking and spaces pages use them
    failed = []
    for page, groups in markers:
        try:
            HOOKS.figure(*groups)
        except HOOKS.FigureError as error:
            failed.append(f"{page.relative_to(ROOT)}: {error}")
    assert not failed, "\n".join(failed)


def test_markers_render_the_files_values_and_fail_on_a_missing_cell(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "t_summary.csv").write_text("comparison,contender,median\nup,a,250.0\nup,b,4e3\n")
    (tmp_path / "t.md").write_text("# T\n\n| seed | far |\n|---|---|\n| `0` | 94 % |\n")
    (tmp_path / "t.json").write_text('{"load": [1.69, 1.2], "steps": 13150}')
    monkeypatch.setattr(HOOKS, "RESULTS", tmp_path)
    figure = HOOKS.figure
    assert figure("t_summary.csv", "up/a", "median") == "250"
    assert figure("t_summary.csv", "up/b", "median") == "4,000"
    assert figure("t_summary.csv", "up/a", "median", "1e6/.0f") == "4000"  # us per call
    assert figure("t_summary.csv", "up/a", "median", "2*.1f") == "500.0"
    assert figure("t.md", "0", "far") == "94 %"
    assert (
        figure("t.json", "load", "0", ".1f") == "1.7" and figure("t.json", "steps", "") == "13,150"
    )
    assert HOOKS._figures_in("at {{ t.md | 0 | far }} and {{t_summary.csv|up/b|median|.0f}}") == (
        "at 94 % and 4000"
    )
    assert HOOKS._figures_in("```\n{{ no.csv | a | b }}\n```") == "```\n{{ no.csv | a | b }}\n```"
    # counts and statistics over the rows that start with ROW's cells
    assert figure("t_summary.csv", "up", "", "rows") == "2"
    assert figure("t_summary.csv", "up", "median", "count=250") == "1"
    assert figure("t_summary.csv", "up", "median", "count>100") == "2"
    assert figure("t_summary.csv", "up", "contender", "count=b") == "1"
    assert figure("t_summary.csv", "up", "median", "min") == "250"
    assert figure("t_summary.csv", "up", "median", "median:,.0f") == "2,125"
    assert figure("t_summary.csv", "up", "median", "max:1e-3*.1f") == "4.0"
    # quartiles as numpy's default percentile: 250 + 0.25 * (4000 - 250)
    assert figure("t_summary.csv", "up", "median", "q1:,.1f") == "1,187.5"
    assert figure("t_summary.csv", "up", "median", "q3:.1f") == "3062.5"
    for bad in [
        ("missing.csv", "up/a", "median"),  # no such file
        ("t_summary.csv", "up", "median"),  # two rows
        ("t_summary.csv", "up/c", "median"),  # no row
        ("t_summary.csv", "up/a", "mean"),  # no column
        ("t.md", "0", "far", ".2f"),  # not a number
        ("t.json", "load", "5"),  # no key
        ("t_summary.csv", "down", "", "rows"),  # no such rows
        ("t_summary.csv", "up", "contender", "min"),  # not numbers
        ("t.md", "0", "far", "count=1"),  # counts come from csv files
    ]:
        with pytest.raises(HOOKS.FigureError):
            figure(*bad)


def test_an_experiment_table_names_each_conditions_env(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    summary = "condition,seeds\nuniform,2\nper,1\n"
    for name in ("mem", "mem_iqm", "cost"):
        (tmp_path / f"{name}_summary.csv").write_text(summary)
    (tmp_path / "mem_runs.csv").write_text(
        "condition,seed,run\nuniform,0,CartPole-v1/uniform/seed-0\n"
        "uniform,1,CartPole-v1/uniform/seed-1\nper,0,Acrobot-v1/per/seed-0\n"
    )
    monkeypatch.setattr(HOOKS, "EXPERIMENTS", tmp_path)
    rows = ["| condition | env | seeds |", "|---|---|---|"]
    expected = "\n".join([*rows, "| uniform | CartPole-v1 | 2 |", "| per | Acrobot-v1 | 1 |"])
    assert HOOKS.experiment_table("mem") == HOOKS.experiment_table("mem_iqm") == expected
    given = "\n".join([*rows, "| uniform | MountainCar-v0 | 2 |", "| per | MountainCar-v0 | 1 |"])
    assert HOOKS.experiment_table("cost", "MountainCar-v0") == given
    with pytest.raises(HOOKS.FigureError, match="env=ENV"):
        HOOKS.experiment_table("cost")  # no runs file and no env given


def test_repo_links_point_at_existing_files() -> None:
    url = "https://github.com/o/r"
    assert HOOKS._repo_links("[a](repo:benchmarks/README.md#x)", url) == (
        f"[a]({url}/blob/main/benchmarks/README.md#x)"
    )
    assert HOOKS._repo_links("[r](repo:benchmarks/results)", url).endswith(
        "/tree/main/benchmarks/results)"
    )
    with pytest.raises(HOOKS.FigureError):
        HOOKS._repo_links("[a](repo:benchmarks/NOPE.md)", url)
    for page in PAGES:
        HOOKS._repo_links(page.read_text(), url)


def test_pages_point_at_no_off_site_file_and_name_no_machine_path() -> None:
    """A README or a results table named in a code span is not on the site: link it with
    ``repo:``. Paths of one machine (a home, a venv) do not belong on a page."""
    for page in PAGES:
        prose = "\n".join(line for _, body in _sections(page.read_text()) for line in body)
        spans = re.findall(r"`([^`\s]+)`", prose)
        off_site = [s for s in spans if re.search(r"(^|/)(README\.md|results/[\w.-]+\.md)$", s)]
        assert not off_site, f"{page.relative_to(ROOT)}: {off_site}"
        text = page.read_text()
        assert not re.search(r"/root/|/home/|/Users/|/work/|\.venv|venv-|/site-packages", text), (
            page
        )


class _Loader(yaml.SafeLoader):
    """mkdocs.yml with its ``!!python/name:`` tags read as None."""


_Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda *_: None)


def _nav(items: list) -> Iterator[tuple[str, str]]:
    """(label, page) of the nav; a section whose first entry is its index page is labelled
    by that page (navigation.indexes)."""
    for item in items:
        if isinstance(item, str):
            continue  # a bare page: mkdocs labels it with its title
        ((label, value),) = item.items()
        if isinstance(value, list):
            if isinstance(value[0], str) and value[0].endswith("index.md"):
                yield label, value[0]
            yield from _nav(value)
        else:
            yield label, value


def _title(page: Path) -> str:
    """The page's first heading, which mkdocs takes as its title."""
    return next(heading for heading, _ in _sections(page.read_text()) if heading)


def test_every_nav_label_is_its_pages_title() -> None:
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=_Loader)
    entries = [(label, page) for label, page in _nav(config["nav"]) if page != "index.md"]
    assert len(entries) > 30  # the home page is labelled Home; its heading is the project's name
    wrong = [
        (label, _title(DOCS / page)) for label, page in entries if label != _title(DOCS / page)
    ]
    assert not wrong, wrong


def test_run_directory_table_names_every_log_file_and_event_kind() -> None:
    from dqnlib.run.log import LOG_FILES

    text = (DOCS / "getting-started.md").read_text()
    table = text[text.index("## What a run directory holds") :].split("\n## ")[0]
    names = re.findall(r"^\| `([^`]+)` \|", table, re.MULTILINE)
    assert {f"{name}.csv" for name in LOG_FILES} <= set(names)
    assert {"config.json", "model.pt", "episodes.png", "checkpoints/"} <= set(names)
    source = "\n".join(path.read_text() for path in (ROOT / "dqnlib").rglob("*.py"))
    kinds = set(re.findall(r"record_event\(\s*\"(\w+)\"", source))
    events = next(line for line in table.split("\n") if line.startswith("| `events.csv`"))
    assert kinds and all(f"`{kind}`" in events for kind in kinds), kinds


def _dqnlib_commands() -> Iterator[tuple[Path, str]]:
    """Every ``dqnlib ...`` command of a page's bash blocks and inline code."""
    for page in PAGES:
        text = page.read_text()
        for block in re.findall(r"```bash\n(.*?)```", text, re.DOTALL):
            for line in block.replace("\\\n", " ").split("\n"):
                for part in line.split("&&"):
                    if part.strip().startswith("dqnlib "):
                        yield page, part.strip()
        prose = re.sub(r"```.*?```", "", text, flags=re.DOTALL)
        for span in re.findall(r"`(dqnlib [^`]+)`", prose):
            words = span.split()  # a whole command, not a mention of one or of its option
            if len(words) > 2 and not words[-1].startswith("-") and "..." not in span:
                yield page, span


def test_every_dqnlib_command_on_a_page_parses() -> None:
    from dqnlib.cli import build_parser

    commands = list(_dqnlib_commands())
    assert any("train --config RUN_DIR/config.json" in command for _, command in commands)
    failed = []
    for page, command in commands:
        try:
            build_parser().parse_args(shlex.split(command, comments=True)[1:])
        except SystemExit:
            failed.append(f"{page.relative_to(ROOT)}: {command}")
    assert not failed, "\n".join(failed)


def test_install_notes_say_what_the_constraints_pin_and_give_the_cpu_route() -> None:
    constraints = (ROOT / ".ci" / "constraints.txt").read_text()
    pins = re.findall(r"^([\w-]+==[\w.]+)$", constraints, re.MULTILINE)
    assert pins == ["torch==" + pins[0].split("==")[1]]  # one pin, torch's
    for path in (ROOT / "README.md", DOCS / "getting-started.md"):
        text = path.read_text()
        assert f"`{pins[0]}`" in text, path
        assert "--index-url https://download.pytorch.org/whl/cpu" in text, path
        assert "CUDA" in text and "only makes pip take the CPU build" not in text, path


def test_every_page_gives_the_test_command_ci_runs() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    (command,) = [line for line in ci.splitlines() if line.startswith("pip install -c")]
    assert "pytest" in command
    for path in (ROOT / "README.md", DOCS / "contributing.md", DOCS / "getting-started.md"):
        lines = [line for line in path.read_text().splitlines() if "-m pytest -q" in line]
        assert command in lines, f"{path.name} gives another test command than .ci/run"
