"""The documentation site builds with ``mkdocs build --strict`` (skipped without mkdocs), and
the built site holds together: internal links resolve, scripts are local, the sitemap lists
the pages. The site is built once for the module."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]
SITE_URL = "https://dqnlib.github.io/dqnlib/"

pytest.importorskip("mkdocs")
pytest.importorskip("material")
pytest.importorskip("mkdocstrings_handlers.python")

ATTR = re.compile(r"""<(a|link|script|img|source)\b[^>]*?\s(href|src)=["']([^"']*)["']""")
ID = re.compile(r"""\sid=["']([^"']+)["']""")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site, built once with ``mkdocs build --strict``."""
    site = tmp_path_factory.mktemp("docs") / "site"
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=400,  # a loaded 2-core machine builds it in minutes
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return site


def test_mkdocs_build_strict(site: Path) -> None:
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


def test_figure_markers_are_rendered(site: Path) -> None:
    """No ``{{ ... }}`` marker or ``repo:`` link reaches a built page."""
    for page in site.rglob("*.html"):
        text = page.read_text()
        prose = re.sub(r"<pre\b.*?</pre>", "", text, flags=re.DOTALL)  # a code block may show one
        assert "{{" not in prose, page  # rendered by docs/hooks.py
        assert 'href="repo:' not in text, page
    benchmarks = (site / "benchmarks" / "index.html").read_text()
    assert "https://github.com/dqnlib/dqnlib/blob/main/benchmarks/README.md" in benchmarks


def _targets(site: Path) -> list[tuple[Path, str]]:
    """Every (page, internal href or src) of the built HTML."""
    found = []
    for page in sorted(site.rglob("*.html")):
        for _tag, _attr, url in ATTR.findall(page.read_text()):
            parts = urlsplit(url)
            if parts.scheme or parts.netloc or url.startswith(("mailto:", "javascript:")):
                continue
            found.append((page, url))
    return found


def _resolve(site: Path, page: Path, path: str) -> Path:
    base = urlsplit(SITE_URL).path  # 404.html links from the site's root path
    if path.startswith(base):
        target = site / unquote(path[len(base) :])
    elif path.startswith("/"):
        return site / "__outside_the_site__"
    else:
        target = page.parent / unquote(path)
    return target / "index.html" if target.is_dir() or path.endswith("/") else target


def test_internal_links_and_images_resolve(site: Path) -> None:
    """Every internal href/src names a file of the site, and every #anchor an id on it."""
    ids: dict[Path, set[str]] = {}
    broken = []
    for page, url in _targets(site):
        path, _, anchor = url.partition("#")
        target = _resolve(site, page, path) if path else page
        if not target.resolve().is_file():
            broken.append(f"{page.relative_to(site)}: {url}")
            continue
        if anchor and target.suffix == ".html":
            if target not in ids:
                ids[target] = set(ID.findall(target.read_text()))
            if unquote(anchor) not in ids[target]:
                broken.append(f"{page.relative_to(site)}: {url} (no such anchor)")
    assert not broken, "\n".join(broken)


def test_scripts_and_styles_are_local(site: Path) -> None:
    """Pages load no script, stylesheet or font from the network (mermaid ships with the
    site; the theme uses the system's fonts), so they read the same offline."""
    remote = []
    for page in site.rglob("*.html"):
        for tag, _attr, url in ATTR.findall(page.read_text()):
            outside = urlsplit(url).netloc and not url.startswith(SITE_URL)  # not canonical
            if tag in ("script", "link") and outside:
                remote.append(f"{page.relative_to(site)}: {url}")
    assert not remote, "\n".join(remote)
    concepts = (site / "concepts" / "index.html").read_text()
    assert 'src="../javascripts/mermaid.tiny.js"' in concepts
    bundled = site / "javascripts" / "mermaid.tiny.js"
    assert bundled.is_file() and bundled.stat().st_size < 3_000_000
    assert "startOnLoad: false" in (site / "javascripts" / "mermaid-init.js").read_text()


def test_sitemap_lists_the_pages(site: Path) -> None:
    tree = ET.parse(site / "sitemap.xml")
    locs = {el.text for el in tree.iter("{http://www.sitemaps.org/schemas/sitemap/0.9}loc")}
    for page in ("", "getting-started/", "concepts/", "benchmarks/", "api/replay/"):
        assert SITE_URL + page in locs, page
    assert len(locs) == len(list(site.rglob("index.html")))


def test_result_tables_show_counts_in_full_and_fractions_short() -> None:
    spec = importlib.util.spec_from_file_location("hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    assert hooks._short("1.315e+04") == "13,150" and hooks._short("5308") == "5,308"
    assert hooks._short("0.6517") == "0.652" and hooks._short("101.5") == "102"
    assert hooks._short("True") == "True" and hooks._short("[1, 2]") == "[1, 2]"


def test_the_presets_page_lists_what_fits_each_env(site: Path) -> None:
    """Rendered from the preset files: a section per env with a row per fitting preset."""
    import html
    import re

    from dqnlib.presets import available_presets

    text = html.unescape(re.sub(r"<[^>]+>", "", (site / "presets" / "index.html").read_text()))
    sections = dict(re.findall(r"\n(\S+)¶\n(.*?)(?=\n\S+¶\n|\Z)", text, flags=re.S))
    for env_id in ("CartPole-v1", "MinAtar/Breakout-v1", "dqnlib/Pick-v1"):
        body = sections[env_id]
        for name in available_presets(env_id):
            assert f"\n{name}" in body or f" {name} " in body, (env_id, name)
    assert "dueling-ddqn-death" in sections["MinAtar/Breakout-v1"]
    assert "dueling-ddqn-death" not in sections["CartPole-v1"]


def test_the_registry_table_lists_every_built_in_part(site: Path) -> None:
    """Generated from the registry (docs/registry_tables.py): every kind, every name."""
    from dqnlib import registry

    concepts = (site / "concepts" / "index.html").read_text()
    table = concepts[concepts.index("<th>kind</th>") :].split("</table>")[0]
    for kind in registry.KINDS:
        row = re.search(rf"<td><code>{kind}</code></td>(.*?)</tr>", table, re.DOTALL)
        assert row, kind
        for name in registry.names(kind):
            where = registry.origin(registry.lookup(kind, name))
            if where.startswith("functools"):
                continue  # a partial (the losses): checked by its name below
            if not where.startswith("dqnlib."):
                continue  # a part another test of this process registered: not built in
            assert f"<code>{name}</code>" in row.group(1), (kind, name)
    assert "<code>huber</code>" in table and "<code>mse</code>" in table


def test_mermaid_loads_only_where_a_diagram_is_drawn(site: Path) -> None:
    for page in site.rglob("*.html"):
        text = page.read_text()
        loads = bool(re.search(r'<script src="[^"]*mermaid\.tiny\.js"', text))
        assert loads == ('class="mermaid"' in text), page


def test_figures_link_to_their_full_size_and_pages_to_their_neighbours(site: Path) -> None:
    for name in ("benchmarks", "results", "experiments"):
        text = (site / name / "index.html").read_text()
        content = text[text.index('<article class="md-content__inner') :].split("</article>")[0]
        images = re.findall(r"<img\b[^>]*>", content)
        linked = re.findall(
            r'<a class="figure-link" href="([^"]+)"[^>]*><img\b[^>]*src="\1"', content
        )
        assert images and len(linked) == len(images), name
    home = (site / "index.html").read_text()
    assert "md-footer__link--next" in home  # navigation.footer: previous/next links


def test_guides_link_the_names_of_the_api_into_the_reference(site: Path) -> None:
    page = (site / "family" / "distributional" / "index.html").read_text()
    assert 'href="../../api/networks/#dqnlib.networks.distributional.CategoricalHead"' in page
    guide = (site / "guides" / "saving-and-exporting" / "index.html").read_text()
    assert "api/plotting/#dqnlib.export." in guide


def test_the_benchmarks_page_is_the_current_results_and_the_archive_the_rest(site: Path) -> None:
    current = (site / "benchmarks" / "index.html").read_text()
    archive = (site / "benchmarks-archive" / "index.html").read_text()
    for name in ("quick-acting.md", "family.md", "offline_peers.md"):
        assert name in current, name
    for name in ("quick.md", "cartpole_solve.md", "baseline_commit-627e18a.md"):
        assert name not in current and name in archive, name
    assert "RuntimeError: SumSegmentTreeFp32 is not available" in archive  # a failed row's reason


def test_the_current_results_show_a_topic_once_and_the_older_topics_a_line_each(
    site: Path,
) -> None:
    """The page keeps its length as results are added: a topic's newest file in full, its
    others linked from it, and past ``TOPICS_SHOWN`` topics a line of links each."""
    spec = importlib.util.spec_from_file_location("pages", ROOT / "docs" / "benchmark_pages.py")
    pages = importlib.util.module_from_spec(spec)
    sys.modules["pages"] = pages  # its dataclass looks its module up
    spec.loader.exec_module(pages)
    assert pages.topic(Path("offline_cartpole_weak.md")) == "offline"
    assert pages.topic(Path("quick-acting_recurrent_w64.md")) == "acting"
    assert pages.topic(Path("full-update.md")) == pages.topic(Path("update.md")) == "update"
    current = [r for r in pages.results() if r.place == "current"]
    topics = pages.by_topic(current)
    assert len({pages.topic(first.path) for first, _ in topics}) == len(topics)
    assert sum(1 + len(others) for _, others in topics) == len(current)
    html = (site / "benchmarks" / "index.html").read_text()
    section = html[html.index('id="current-results"') :]
    shown = min(len(topics), pages.TOPICS_SHOWN)
    assert section.count("<h3") == shown + (len(topics) > pages.TOPICS_SHOWN)
    for first, others in topics[pages.TOPICS_SHOWN :]:
        assert all(r.path.name in section for r in (first, *others))
