"""Hostile use of the command line (issue 16): every case through ``python -m dqnlib``.

Each case runs dqnlib as a subprocess in its own temporary working directory. A refused case
must exit with code 2 and print one line, ``dqnlib <command>: error: ...``, naming what is
wrong, with no traceback and no advice to load with ``weights_only=False``; no file in the
working directory may change (the run directory may be left empty, nothing more). A case that
is allowed (a continuation) must succeed and keep every row logged before it.

One tiny run (CartPole-v1, 400 steps, checkpoints about every 100) is trained once for the
module and copied into each case that needs it. The cases are independent processes, so they
run a few at a time in a thread pool started by the first test (the base run trains beside
the cases that do not need it); each test waits for its own case and re-raises what that
case asserted. Continuations compare logged values with the wall-clock columns dropped.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest
from hostile_cases import (
    REFUSALS,
    _refusal,
)
from hostile_helpers import (
    BASE_STEPS,
    WORKERS,
    ckpt_steps,
    dqnlib,
    train_new,
)
from hostile_scenarios import (
    SCENARIOS,
    SLOW_TIER,
    WITHOUT_BASE,
)


# --------------------------------------------------------------------------- fixtures
def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)[:60].strip("_")


def _train_base(cwd: Path) -> Path:
    """One tiny finished run: CartPole-v1, 400 steps, a checkpoint about every 100 steps."""
    cwd.mkdir(parents=True)
    result = dqnlib(cwd, *train_new())
    assert result.rc == 0, result
    run = cwd / "run"
    assert f"done: {BASE_STEPS} steps" in result.stdout, result
    assert len(ckpt_steps(run)) >= 2, result
    assert (run / "updates.csv").is_file(), "the base run made no updates"
    return run


def _run(job: Callable[[Path, Path | None], None], cwd: Path, base: Future | None) -> None:
    job(cwd, None if base is None else base.result())


@pytest.fixture(scope="module")
def cases(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Future]:
    """Every selected case of this module, running a few at a time; the base run trains
    meanwhile, beside the cases that do not need it."""
    selected = {
        item.callspec.params["name"]
        for item in request.session.items
        if item.module is sys.modules[__name__] and hasattr(item, "callspec")
        and "name" in item.callspec.params
    }  # fmt: skip
    root = tmp_path_factory.mktemp("cases")
    pool = ThreadPoolExecutor(WORKERS)
    base = pool.submit(_train_base, root / "base")
    jobs: list[tuple[str, bool, Callable[[Path, Path | None], None]]] = [
        *((name, name not in WITHOUT_BASE, fn) for name, fn in SCENARIOS.items()),
        *((name, case.base, lambda cwd, run, case=case: _refusal(cwd, case, run))
          for name, case in REFUSALS.items()),
    ]  # fmt: skip
    jobs.sort(key=lambda job: job[1])  # those without the base run first, while it trains
    futures: dict[str, Future] = {}
    for name, needs_base, job in jobs:
        if name in selected:
            futures[name] = pool.submit(_run, job, root / _slug(name), base if needs_base else None)
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


def _tiered(names: list[str]) -> list:
    """The names, those of ``SLOW_TIER`` marked ``long`` (run after the README's command)."""
    unknown = SLOW_TIER - set(REFUSALS) - set(SCENARIOS)
    assert not unknown, f"SLOW_TIER names no case: {sorted(unknown)}"
    return [pytest.param(n, marks=pytest.mark.long) if n in SLOW_TIER else n for n in names]


@pytest.mark.parametrize("name", _tiered(list(REFUSALS)))
def test_refused_with_one_line_and_nothing_changed(name: str, cases: dict[str, Future]) -> None:
    cases[name].result()


@pytest.mark.parametrize("name", _tiered(list(SCENARIOS)))
def test_allowed_case_succeeds_and_keeps_every_row(name: str, cases: dict[str, Future]) -> None:
    cases[name].result()
