"""Interleaved contender runs: each round runs every contender once, so machine drift cancels.

A `Comparison` holds contenders; each contender's `setup` (untimed) returns a trial callable that
runs one timed repeat and returns a `Measurement`. Contenders that cannot run raise `Skip` (from
setup, with the stated reason); a trial that raises is recorded as an error and dropped.
"""

from __future__ import annotations

import importlib
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import ModuleType

SLOW_TRIAL_S = 10.0  # trials longer than this are logged one by one


class Skip(Exception):  # noqa: N818 (a skip is not an error)
    """Raised by a contender's setup when it cannot run here; the message is the reason."""


def require(module: str) -> ModuleType:
    """Import `module` or raise `Skip` naming it and the import error."""
    try:
        return importlib.import_module(module)
    except Exception as exc:  # an import can fail with any error, not only ImportError
        raise Skip(f"{module} not importable: {type(exc).__name__}: {exc}") from exc


@dataclass
class Measurement:
    """One trial's metrics (name -> value) and optional per-trial series rows (e.g. eval curves)."""

    metrics: dict[str, float]
    series: list[dict[str, float]] = field(default_factory=list)


Trial = Callable[[int], Measurement]  # argument: the 0-based round (a seed for solve runs)


@dataclass(frozen=True)
class Contender:
    """A named contender; `setup()` does untimed preparation and returns the trial callable."""

    name: str
    setup: Callable[[], Trial]


@dataclass(frozen=True)
class Comparison:
    """Contenders measured on the same task. `reference` names the contender the ratios use."""

    name: str
    description: str
    units: dict[str, str]
    contenders: Sequence[Contender]
    reference: str


@dataclass
class ContenderResult:
    """Everything recorded for one contender in one comparison."""

    name: str
    status: str = "ok"  # "ok", "skipped" or "error"
    reason: str = ""
    values: dict[str, list[float]] = field(default_factory=dict)
    series: list[dict[str, float]] = field(default_factory=list)

    def median(self, metric: str) -> float:
        """Median over the recorded rounds (nan when none)."""
        vals = [v for v in self.values.get(metric, []) if v == v]
        return statistics.median(vals) if vals else float("nan")


@dataclass
class ComparisonResult:
    """The outcome of `run_comparison`, in contender order."""

    comparison: Comparison
    contenders: list[ContenderResult]
    wall_s: float

    def reference(self) -> ContenderResult | None:
        """The declared reference if it ran, else the first contender that ran."""
        ran = [c for c in self.contenders if c.status == "ok" and c.values]
        for c in ran:
            if c.name == self.comparison.reference:
                return c
        return ran[0] if ran else None

    def paired_ratio(self, contender: ContenderResult, metric: str) -> float:
        """Median over rounds of reference/contender for the same round (nan if undefined)."""
        ref = self.reference()
        if ref is None:
            return float("nan")
        pairs = zip(ref.values.get(metric, []), contender.values.get(metric, []), strict=False)
        ratios = [r / c for r, c in pairs if c == c and r == r and c != 0]
        return statistics.median(ratios) if ratios else float("nan")

    def ratio_of_medians(self, contender: ContenderResult, metric: str) -> float:
        """Reference median divided by the contender's median (nan if undefined)."""
        ref = self.reference()
        if ref is None:
            return float("nan")
        denominator = contender.median(metric)
        if denominator != denominator or denominator == 0:
            return float("nan")
        return ref.median(metric) / denominator


def run_comparison(
    comparison: Comparison,
    rounds: int,
    log: Callable[[str], None] = print,
    on_round: Callable[[ComparisonResult], None] | None = None,
) -> ComparisonResult:
    """Set up every contender, then run `rounds` rounds of A B C, A B C, ...

    `on_round` gets the result so far after every round (to keep partial files).
    """
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    start = time.perf_counter()
    results: list[ContenderResult] = []
    trials: dict[str, Trial] = {}
    for contender in comparison.contenders:
        result = ContenderResult(contender.name)
        results.append(result)
        try:
            trials[contender.name] = contender.setup()
        except Skip as exc:
            result.status, result.reason = "skipped", str(exc)
            log(f"  {contender.name}: skipped ({exc})")
        except Exception as exc:  # a peer failing at setup is a finding, not a crash
            result.status, result.reason = "error", f"{type(exc).__name__}: {exc}"
            log(f"  {contender.name}: error at setup ({result.reason})")
    for round_index in range(rounds):
        if not trials:
            break
        for result in results:
            trial = trials.get(result.name)
            if trial is None:
                continue
            reset_process_state()
            trial_start = time.perf_counter()
            try:
                measurement = trial(round_index)
            except Exception as exc:
                result.status, result.reason = "error", f"{type(exc).__name__}: {exc}"
                log(f"  {result.name}: error in round {round_index} ({result.reason})")
                del trials[result.name]
                continue
            for metric, value in measurement.metrics.items():
                result.values.setdefault(metric, []).append(float(value))
            for row in measurement.series:
                result.series.append({"round": round_index, **row})
            seconds = time.perf_counter() - trial_start
            if seconds > SLOW_TRIAL_S:
                log(f"    {result.name} done in {seconds:.0f} s")
        shown = ", ".join(
            f"{r.name}={_first_value(r, round_index)}" for r in results if r.name in trials
        )
        log(f"  round {round_index + 1}/{rounds}: {shown}")
        if on_round is not None:
            on_round(ComparisonResult(comparison, results, time.perf_counter() - start))
    return ComparisonResult(comparison, results, time.perf_counter() - start)


def reset_process_state() -> None:
    """Give the next trial a fresh process's CPU float mode: denormals kept, not flushed.

    One contender's process-wide setting must not leak into the next one's trial; a contender
    that flushes denormals (dqnlib's ``build_trainer`` does by default) sets it itself.
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_flush_denormal(False)


def _first_value(result: ContenderResult, round_index: int) -> str:
    for values in result.values.values():
        if len(values) > round_index:
            return f"{values[round_index]:.4g}"
    return "-"


def timed_rate(operations: int, body: Callable[[], None]) -> float:
    """Run `body` (which performs `operations` operations) and return operations per second."""
    start = time.perf_counter()
    body()
    return operations / (time.perf_counter() - start)
