"""Re-run every learning test (marker ``learning``) on further seeds and print a table.

A learning test's assertion must hold for what the method guarantees, not for the one seed
it was written with on one CPU. This runs the learning tests once per seed offset (each
test's training seeds become ``seed + offset``, read from ``DQNLIB_TEST_SEED_OFFSET`` by
``tests/learning_seeds.py``) and prints, for each test, on how many offsets it passed::

    python tests/seed_check.py                 # offsets 1..5, the default suite's tests
    python tests/seed_check.py --tier all      # with the slow tier's learning tests too
    python tests/seed_check.py --offsets 3 --jobs 1 -k family
    python tests/seed_check.py --broken        # lr 0: every learning test must fail

Each offset is one pytest process (``--jobs`` at a time, 2 by default); its JUnit XML goes
to ``--out`` (the table is rebuilt from the files there with ``--table-only``). The exit
status is 1 when a test failed on any offset. With ``--broken`` every optimizer step runs
at learning rate 0 (``tests/broken_learning/sitecustomize.py``, in every process of the
run) on the tests' own seeds: a learning test that still passes asserts nothing the
training gave, and the exit status is 1.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIERS = {"default": "learning and not soak and not long", "all": "learning"}
# Learning tests whose assertion is a property that holds without learning too (they are
# learning tests for their dependence on the seed): they pass at learning rate 0.
HOLDS_WITHOUT_LEARNING = {
    "tests/test_divergence.py::test_a_healthy_run_is_never_flagged": "no false alarm",
}


def run_offset(
    offset: int, marker: str, keyword: str | None, out: Path, broken: bool = False
) -> Path:
    """One pytest process over the learning tests with the seeds shifted by ``offset``
    (``broken``: every optimizer step at learning rate 0)."""
    name = "broken" if broken else f"offset-{offset}"
    xml = out / f"{name}.xml"
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", marker,
               f"--junitxml={xml}", "-o", "junit_family=xunit1"]  # fmt: skip
    if keyword:
        command += ["-k", keyword]
    env = {**os.environ, "DQNLIB_TEST_SEED_OFFSET": str(offset)}
    if broken:
        path = [str(Path(__file__).with_name("broken_learning")), env.get("PYTHONPATH", "")]
        env.update(DQNLIB_TEST_LR_ZERO="1", PYTHONPATH=os.pathsep.join(filter(None, path)))
    with (out / f"{name}.log").open("w") as log:
        subprocess.run(command, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    return xml


def outcomes(xml: Path) -> dict[str, str]:
    """Test id -> passed, failed or skipped, from one JUnit XML file."""
    results = {}
    for case in ET.parse(xml).getroot().iter("testcase"):
        module = case.get("classname", "").replace(".", "/")
        name = f"{module}.py::{case.get('name')}"
        if case.find("failure") is not None or case.find("error") is not None:
            results[name] = "failed"
        elif case.find("skipped") is not None:
            results[name] = "skipped"
        else:
            results[name] = "passed"
    return results


def table(offsets: list[int], out: Path) -> tuple[str, bool]:
    per_offset = {k: outcomes(out / f"offset-{k}.xml") for k in offsets}
    names = sorted({name for results in per_offset.values() for name in results})
    width = max([len(n) for n in names] + [4])
    lines = [f"{'test':<{width}}  passed  failed on offsets", "-" * (width + 30)]
    all_passed = True
    for name in names:
        got = {k: per_offset[k].get(name, "missing") for k in offsets}
        ran = [k for k in offsets if got[k] != "skipped"]
        if not ran:
            lines.append(f"{name:<{width}}  skipped")
            continue
        failed = [k for k in ran if got[k] != "passed"]
        all_passed &= not failed
        passed = f"{len(ran) - len(failed)}/{len(ran)}"
        lines.append(f"{name:<{width}}  {passed:>6}  {' '.join(map(str, failed))}")
    return "\n".join(lines), all_passed


def broken_table(out: Path) -> tuple[str, bool]:
    results = outcomes(out / "broken.xml")
    width = max([len(n) for n in results] + [4])
    lines = [f"{'test':<{width}}  with learning rate 0", "-" * (width + 24)]
    as_it_must = True
    for name, outcome in sorted(results.items()):
        if name in HOLDS_WITHOUT_LEARNING:
            verdict = f"{outcome} (a property: {HOLDS_WITHOUT_LEARNING[name]})"
        elif outcome == "passed":
            verdict, as_it_must = "PASSES: it asserts nothing the training gave", False
        else:
            verdict = f"{outcome}, as it must"
        lines.append(f"{name:<{width}}  {verdict}")
    return "\n".join(lines), as_it_must


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--offsets", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--tier", choices=sorted(TIERS), default="default",
                        help="default: the learning tests of the README's command; all: "
                        "with the slow tier's (markers soak and long)")  # fmt: skip
    parser.add_argument("-k", dest="keyword", help="only the tests pytest -k selects")
    parser.add_argument("--jobs", type=int, default=2, help="pytest processes at a time")
    parser.add_argument(
        "--out", type=Path, default=Path(tempfile.gettempdir()) / "dqnlib-seed-check"
    )
    parser.add_argument("--broken", action="store_true",
                        help="run once on the tests' own seeds at learning rate 0")  # fmt: skip
    parser.add_argument("--table-only", action="store_true",
                        help="print the table from the XML files already in --out")  # fmt: skip
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    marker = TIERS[args.tier]
    if args.broken:
        if not args.table_only:
            run_offset(0, marker, args.keyword, args.out, broken=True)
        text, all_failed = broken_table(args.out)
        print(text)
        return 0 if all_failed else 1
    if not args.table_only:
        with ThreadPoolExecutor(args.jobs) as pool:
            list(pool.map(lambda k: run_offset(k, marker, args.keyword, args.out), args.offsets))
    text, all_passed = table(args.offsets, args.out)
    print(text)
    return 0 if all_passed else 1


if __name__ == "__main__":
    sys.exit(main())
