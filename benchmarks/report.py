"""Result files: raw and summary CSV, a markdown table, a bar plot, eval curves, machine record."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path

from benchmarks.harness import ComparisonResult

SUMMARY_FIELDS = (
    "comparison",
    "contender",
    "status",
    "metric",
    "unit",
    "n",
    "median",
    "min",
    "max",
    "reference",
    "paired_ratio",
    "ratio_of_medians",
    "reason",
)


def summary_rows(results: Sequence[ComparisonResult]) -> list[dict[str, object]]:
    """One row per (comparison, contender, metric); skipped and failed contenders get one row."""
    rows: list[dict[str, object]] = []
    for result in results:
        ref = result.reference()
        for contender in result.contenders:
            base = {
                "comparison": result.comparison.name,
                "contender": contender.name,
                "status": contender.status,
                "reference": ref.name if ref else "",
                "reason": contender.reason,
            }
            if not contender.values:
                rows.append({**base, "metric": "", "unit": "", "n": 0})
                continue
            for metric, values in contender.values.items():
                finite = [v for v in values if not math.isnan(v)]
                rows.append(
                    {
                        **base,
                        "metric": metric,
                        "unit": result.comparison.units.get(metric, ""),
                        "n": len(values),
                        "median": contender.median(metric),
                        "min": min(finite) if finite else float("nan"),
                        "max": max(finite) if finite else float("nan"),
                        "paired_ratio": result.paired_ratio(contender, metric),
                        "ratio_of_medians": result.ratio_of_medians(contender, metric),
                    }
                )
    return rows


def write_raw_csv(results: Sequence[ComparisonResult], path: Path) -> None:
    """Every recorded value: comparison, contender, metric, round, value."""
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["comparison", "contender", "metric", "round", "value"])
        for result in results:
            for contender in result.contenders:
                for metric, values in contender.values.items():
                    for round_index, value in enumerate(values):
                        writer.writerow(
                            [result.comparison.name, contender.name, metric, round_index, value]
                        )


def write_series_csv(results: Sequence[ComparisonResult], path: Path) -> bool:
    """Per-trial series rows (e.g. evaluation curves); returns whether any were written."""
    rows = [
        {"comparison": r.comparison.name, "contender": c.name, **row}
        for r in results
        for c in r.contenders
        for row in c.series
    ]
    if not rows:
        return False
    fields = list(dict.fromkeys(key for row in rows for key in row))
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    return True


def write_summary_csv(rows: Sequence[dict[str, object]], path: Path) -> None:
    """The summary rows as CSV."""
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=SUMMARY_FIELDS)
        writer.writeheader()
        writer.writerows(rows)


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.4g}"
    return str(value)


def markdown(
    results: Sequence[ComparisonResult],
    rows: Sequence[dict[str, object]],
    machine: dict[str, object],
    suite: str,
) -> str:
    """A markdown report: the machine, then one table per comparison."""
    packages = machine.get("packages", {})
    versions = ", ".join(f"{k} {v}" for k, v in packages.items() if v)  # type: ignore[union-attr]
    lines = [
        f"# Benchmark results: suite `{suite}`",
        "",
        f"Machine: {machine['cpu_model']}, {machine['cpus_usable']} usable cores, "
        f"torch threads {machine['torch_threads']}, "
        f"load at start {machine['load_average_at_start']}.",
        f"Versions: {versions}.",
        "",
        "Ratio = reference median / this contender's median; 'paired' is the median of the",
        "per-round ratios (rounds interleave the contenders, so drift cancels).",
        "",
    ]
    for result in results:
        comparison = result.comparison
        ref = result.reference()
        fallback = ref is not None and ref.name != comparison.reference
        lines += [
            f"## {comparison.name}",
            "",
            comparison.description,
            "",
            f"Reference: `{ref.name if ref else '-'}`"
            + (f" (declared reference `{comparison.reference}` did not run)" if fallback else "")
            + f"; wall time {result.wall_s:.1f} s.",
            "",
            "| contender | metric | median | min | max | n | ratio (paired) | ratio (medians) "
            "| note |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in rows:
            if row["comparison"] != comparison.name:
                continue
            note = row["reason"] if row["status"] != "ok" else ""
            metric = f"{row['metric']} ({row['unit']})" if row.get("unit") else row["metric"]
            cells = [
                f"`{row['contender']}`",
                metric,
                *(_fmt(row.get(k, "")) for k in ("median", "min", "max", "n")),
                _fmt(row.get("paired_ratio", "")),
                _fmt(row.get("ratio_of_medians", "")),
                f"{row['status']}: {note}" if note else "",
            ]
            lines.append("| " + " | ".join(str(c).replace("|", "/") for c in cells) + " |")
        lines.append("")
    return "\n".join(lines)


def plot(results: Sequence[ComparisonResult], path: Path) -> bool:
    """Bar chart of medians (min-max whiskers), one panel per comparison metric."""
    panels = [
        (result, metric)
        for result in results
        for metric in dict.fromkeys(m for c in result.contenders for m in c.values)
    ]
    if not panels:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = min(2, len(panels))  # two panels a row: text of 9 px or more at 600 px wide
    rows = math.ceil(len(panels) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False)
    for axis, (result, metric) in zip(axes.flat, panels, strict=False):
        ran = [c for c in result.contenders if metric in c.values]
        raw_medians = [c.median(metric) for c in ran]
        medians = [m if math.isfinite(m) else 0.0 for m in raw_medians]
        finite = [[v for v in c.values[metric] if math.isfinite(v)] for c in ran]
        low = [max(m - min(f), 0.0) if f else 0.0 for m, f in zip(medians, finite, strict=True)]
        high = [max(max(f) - m, 0.0) if f else 0.0 for m, f in zip(medians, finite, strict=True)]
        axis.bar(range(len(ran)), medians, yerr=[low, high], capsize=3, color="tab:blue")
        for x, m in enumerate(raw_medians):
            if not math.isfinite(m):  # e.g. never solved: no bar, say why
                axis.annotate("never" if m > 0 else "n/a", (x, 0), ha="center", va="bottom")
        axis.set_xticks(range(len(ran)), [c.name for c in ran], rotation=30, ha="right")
        unit = result.comparison.units.get(metric, "")
        axis.set_title(f"{result.comparison.name}\n{metric}", fontsize=10)
        axis.set_ylabel(unit, fontsize=10)
        axis.tick_params(labelsize=10)
    for axis in list(axes.flat)[len(panels) :]:
        axis.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def load(out_dir: Path, tag: str) -> list[ComparisonResult]:
    """The results of a committed run, read back from its ``TAG_raw.csv`` (the rounds) and
    ``TAG_summary.csv`` (units, statuses, reasons): enough to draw its figure again."""
    from benchmarks.harness import Comparison, ContenderResult

    with (out_dir / f"{tag}_summary.csv").open(newline="") as handle:
        summary = list(csv.DictReader(handle))
    with (out_dir / f"{tag}_raw.csv").open(newline="") as handle:
        raw = list(csv.DictReader(handle))
    results: dict[str, dict[str, ContenderResult]] = {}
    units: dict[str, dict[str, str]] = {}
    references: dict[str, str] = {}
    for row in summary:
        contenders = results.setdefault(row["comparison"], {})
        contender = contenders.setdefault(row["contender"], ContenderResult(row["contender"]))
        contender.status, contender.reason = row["status"], row["reason"]
        if row["metric"]:
            units.setdefault(row["comparison"], {})[row["metric"]] = row["unit"]
        references[row["comparison"]] = row["reference"]
    for row in raw:
        contender = results[row["comparison"]][row["contender"]]
        contender.values.setdefault(row["metric"], []).append(float(row["value"]))
    return [
        ComparisonResult(
            Comparison(name, "", units.get(name, {}), [], references[name]),
            list(contenders.values()),
            wall_s=float("nan"),
        )
        for name, contenders in results.items()
    ]


def plot_curves(results: Sequence[ComparisonResult], path: Path) -> bool:
    """Evaluation curves (mean greedy return vs env steps) from series rows with those columns."""
    curves = [
        (r, c)
        for r in results
        for c in r.contenders
        if c.series and {"env_step", "eval_return"} <= c.series[0].keys()
    ]
    if not curves:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axis = plt.subplots(figsize=(7, 4))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for index, (_result, contender) in enumerate(curves):
        color = colors[index % len(colors)]
        for round_index in sorted({row["round"] for row in contender.series}):
            points = [row for row in contender.series if row["round"] == round_index]
            axis.plot(
                [p["env_step"] for p in points],
                [p["eval_return"] for p in points],
                color=color,
                alpha=0.6,
                label=contender.name if round_index == 0 else None,
            )
    axis.axhline(475, color="grey", linestyle="--", linewidth=1)
    axis.set_xlabel("env steps")
    axis.set_ylabel("greedy evaluation return (mean of episodes)")
    axis.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def write_all(
    results: Sequence[ComparisonResult],
    machine: dict[str, object],
    out_dir: Path,
    tag: str,
    plots: bool = True,
) -> list[Path]:
    """Write every result file for one run under `out_dir` with names starting `tag`
    (`plots=False`: the CSV, markdown and machine files only)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = summary_rows(results)
    written = [out_dir / f"{tag}_raw.csv", out_dir / f"{tag}_summary.csv", out_dir / f"{tag}.md"]
    write_raw_csv(results, written[0])
    write_summary_csv(rows, written[1])
    written[2].write_text(markdown(results, rows, machine, tag), encoding="utf-8")
    machine_path = out_dir / f"{tag}_machine.json"
    machine_path.write_text(json.dumps(machine, indent=2) + "\n", encoding="utf-8")
    written.append(machine_path)
    writers = [(out_dir / f"{tag}_series.csv", write_series_csv)]
    if plots:
        writers += [(out_dir / f"{tag}.png", plot), (out_dir / f"{tag}_curves.png", plot_curves)]
    for path, writer in writers:
        if writer(results, path):
            written.append(path)
    return written
