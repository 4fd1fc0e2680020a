"""Figures and tables of the thesis experiments from their experiment directory.

    dqnlib experiment examples/thesis/thesis.toml --jobs 2     # trains (resumable)
    python -m examples.thesis.report experiments/thesis        # writes docs/experiments/

Per figure: ``NAME_episodes.csv`` (condition, seed, episode, env step, length, random,
epsilon, wall time), ``NAME_runs.csv`` (per run), ``NAME_summary.csv`` (the thesis' measures
per condition), ``NAME_iqm_summary.csv`` (IQM and mean over seeds with 95% stratified-bootstrap
CIs, from ``dqnlib.experiments.compare``) and ``NAME.png``. Only finished runs are read, so
the report of a half-trained experiment is consistent, if smaller.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from dqnlib.experiments.compare import collect, format_number, summary_table
from dqnlib.experiments.runner import is_finished, load_experiment, run_dir_of
from examples.thesis.common import (
    FIGURES,
    OUT,
    Figure,
    condition_table,
    plot_conditions,
    summarise_run,
)

COLUMNS = ["episode", "step", "length", "random", "epsilon", "wall_time"]


def figure_report(exp_dir: Path, figure: Figure, out: Path) -> pd.DataFrame | None:
    """Write one figure's CSVs, tables and plot; returns its summary table (None: no run)."""
    spec = load_experiment(exp_dir)
    labels = dict(figure.conditions)
    frames, rows = [], []
    for run in spec.runs():
        run_dir = run_dir_of(exp_dir, run)
        if run.condition.name not in labels or not is_finished(run_dir):
            continue
        episodes = pd.read_csv(run_dir / "episodes.csv")
        label = labels[run.condition.name]
        frames.append(episodes[COLUMNS].assign(condition=label, seed=run.seed))
        cost = {
            "steps": int(episodes["step"].iloc[-1]),
            "train_seconds": float(episodes["wall_time"].iloc[-1]),
        }
        rows.append(
            {"condition": label, "seed": run.seed, "run": run.key, **summarise_run(episodes, cost)}
        )
    if not frames:
        return None
    order = {label: i for i, (_, label) in enumerate(figure.conditions)}
    per_episode = pd.concat(frames, ignore_index=True).assign(
        rank=lambda f: f["condition"].map(order)
    )
    per_episode = per_episode.sort_values(["rank", "seed"], kind="stable")
    per_episode = per_episode[["condition", "seed", *COLUMNS]]
    out.mkdir(parents=True, exist_ok=True)
    per_episode.to_csv(out / f"{figure.name}_episodes.csv", index=False)
    summary = pd.DataFrame(rows).assign(rank=lambda f: f["condition"].map(order))
    summary = summary.sort_values(["rank", "seed"], kind="stable").drop(columns="rank")
    summary.to_csv(out / f"{figure.name}_runs.csv", index=False, float_format="%.4g")
    plot_conditions(per_episode, out / f"{figure.name}.png", title=figure.title)
    table = condition_table(summary)
    table.to_csv(out / f"{figure.name}_summary.csv", index=False, float_format="%.4g")
    iqm = iqm_table(exp_dir, figure)
    iqm.to_csv(out / f"{figure.name}_iqm_summary.csv", index=False, float_format="%.4g")
    print(figure.name)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(iqm.to_string(index=False), flush=True)
    return table


def iqm_table(exp_dir: Path, figure: Figure) -> pd.DataFrame:
    """IQM and mean with 95% CIs of the final return (the last 20 training episodes), the area
    under the training curve and the steps until its trailing mean of 20 reaches 475 (a run
    that never does counts at its budget and in the 'reached' column)."""
    labels = dict(figure.conditions)
    runs = [r for r in collect([exp_dir])[0] if r.condition in labels]
    for run in runs:
        run.condition = labels[run.condition]
    table = summary_table(
        sorted(runs, key=lambda r: list(labels.values()).index(r.condition)), threshold=475.0
    )
    keep = ["condition", "runs"]
    for name in ("final return", "area", "steps to threshold"):
        for statistic in ("iqm", "mean"):
            column = f"{name} {statistic}"
            pairs = zip(table[column], table[f"{column} ci"], strict=True)
            table[column] = [f"{format_number(v)} {ci}" for v, ci in pairs]
            keep.append(f"{name} {statistic}")
    table["reached 475"] = table["reached threshold"]
    return table[[*keep, "reached 475"]]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("exp_dir", type=Path, help="the experiment directory of thesis.toml")
    parser.add_argument("--out", type=Path, default=OUT, help="where the outputs go")
    args = parser.parse_args(argv)
    for figure in FIGURES:
        if figure_report(args.exp_dir, figure, args.out) is None:
            print(f"{figure.name}: no finished run yet")


if __name__ == "__main__":
    main()
