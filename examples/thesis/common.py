"""Shared machinery of the thesis experiments: run conditions over seeds, summarise, plot.

Each condition is a preset plus ``--set``-style overrides, trained for a fixed number of env
steps. A run's directory lives under ``runs/thesis/`` named by a hash of everything that
defines it and is reused when complete, so a command can be rerun with more seeds and only the
new seeds train (and two experiments that share a condition share its runs). The combined
per-episode CSV, a per-run summary CSV and the figure go to ``docs/experiments/``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from dqnlib.build import build_trainer
from dqnlib.config import Config
from dqnlib.presets import resolve_config

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "runs" / "thesis"
OUT = ROOT / "docs" / "experiments"
MAX_SCORE = 500
SOLVE_STREAK = 5
STEPS = 30_000
RAW_SEEDS = 3

#: Every experiment uses the shipped CartPole ``ddqn``/``dqn`` presets (256x256 MLP, 3-step
#: returns, one gradient step per env step, epsilon 1 -> 0.02 over 5,000 steps) with two
#: changes: no greedy evaluation and no early stopping, as the thesis plots training episodes.
COMMON = ("eval.every_steps=0", "early_stop.threshold=null")


@dataclass(frozen=True)
class Condition:
    """One curve of a figure: a name, a preset and the overrides that define it."""

    name: str
    preset: str
    overrides: tuple[str, ...] = ()


@dataclass(frozen=True)
class Experiment:
    """A figure: its file stem, title and conditions."""

    name: str
    title: str
    conditions: tuple[Condition, ...]


def run_dir_of(condition: Condition, seed: int, steps: int) -> tuple[Path, Config]:
    """The run directory (named by a hash of the resolved config) and the config."""
    config = resolve_config(
        "CartPole-v1",
        condition.preset,
        seed=seed,
        steps=steps,
        overrides=[*COMMON, *condition.overrides],
    )
    digest = hashlib.sha1(config.to_json().encode()).hexdigest()[:12]
    return RUNS / f"{condition.preset}-s{seed}-{digest}", config


def identity(condition: Condition, seed: int, steps: int) -> dict:
    """What a run was asked to be, saved in its ``done.json`` (the library's defaults may
    change later, and with them the config hash, but not this)."""
    return {"preset": condition.preset, "overrides": list(condition.overrides),
            "seed": seed, "total_steps": steps}  # fmt: skip


def find_run(condition: Condition, seed: int, steps: int) -> Path | None:
    """The newest finished run of this condition and seed, whatever library version ran it."""
    wanted = identity(condition, seed, steps)
    found = [
        done.parent
        for done in RUNS.glob("*/done.json")
        if {k: v for k, v in json.loads(done.read_text()).items() if k in wanted} == wanted
    ]
    return max(found, key=lambda d: (d / "done.json").stat().st_mtime, default=None)


def run_one(condition: Condition, seed: int, steps: int) -> Path:
    """Train one seed of one condition for ``steps`` env steps (or reuse its finished run)."""
    run_dir, config = run_dir_of(condition, seed, steps)
    done = run_dir / "done.json"
    if done.is_file():
        return run_dir
    for stale in run_dir.glob("*.csv"):
        stale.unlink()
    trainer = build_trainer(config, run_dir, progress=False)
    state = trainer.run()
    summary = {
        **identity(condition, seed, steps),
        "episodes": state.episodes,
        "steps": state.step,
        "updates": trainer.agent.num_updates,
        "train_seconds": state.train_seconds,
    }
    done.write_text(json.dumps(summary))
    print(f"{condition.name}, seed {seed} ({run_dir.name}): {summary}", flush=True)
    return run_dir


def solve_index(lengths: np.ndarray, learning: np.ndarray) -> int | None:
    """Index of the episode that completes the first run of ``SOLVE_STREAK`` maximal scores
    (counting only learning episodes, i.e. not the fully random ones); None if never."""
    streak = 0
    for i, (length, counts) in enumerate(zip(lengths, learning, strict=True)):
        if not counts:
            continue
        streak = streak + 1 if length >= MAX_SCORE else 0
        if streak >= SOLVE_STREAK:
            return i
    return None


def summarise_run(episodes: pd.DataFrame, done: dict) -> dict:
    """Steps to solve, stability after solving and cost of one run."""
    lengths = episodes["length"].to_numpy()
    learning = ~episodes["random"].to_numpy(dtype=bool)
    solved = solve_index(lengths, learning)
    after = slice(solved + 1, None) if solved is not None else slice(0, 0)
    tail = lengths[after][learning[after]]
    has_tail = len(tail) > 0
    return {
        "solved": solved is not None,
        "solve_episode": np.nan if solved is None else solved,
        "solve_step": np.nan if solved is None else int(episodes["step"].iloc[solved]),
        "episodes_after_solve": len(tail),
        "max_score_fraction_after_solve": np.mean(tail >= MAX_SCORE) if has_tail else np.nan,
        "mean_length_after_solve": np.mean(tail) if has_tail else np.nan,
        "min_length_after_solve": np.min(tail) if has_tail else np.nan,
        "mean_length_last_20": float(np.mean(lengths[learning][-20:])),
        "steps": done["steps"],
        "updates": done["updates"],
        "train_seconds": done["train_seconds"],
        "us_per_step": 1e6 * done["train_seconds"] / done["steps"],
    }


def run_experiment(experiment: Experiment, seeds: Sequence[int], steps: int) -> None:
    """Train every condition over every seed (finished runs are reused), then report."""
    for condition in experiment.conditions:
        for seed in seeds:
            run_one(condition, seed, steps)
    report(experiment, seeds, steps)


def report(experiment: Experiment, seeds: Sequence[int], steps: int) -> pd.DataFrame | None:
    """Write the CSVs, the table and the figure from the finished runs among ``seeds``."""
    frames, rows = [], []
    for condition in experiment.conditions:
        for seed in seeds:
            run_dir = find_run(condition, seed, steps)
            if run_dir is None:
                continue
            episodes_df = pd.read_csv(run_dir / "episodes.csv")
            done = json.loads((run_dir / "done.json").read_text())
            frames.append(
                episodes_df[["episode", "step", "length", "random", "epsilon", "wall_time"]].assign(
                    condition=condition.name, seed=seed
                )
            )
            lr = json.loads((run_dir / "config.json").read_text())["agent"]["lr"]
            rows.append({"condition": condition.name, "seed": seed, "lr": lr, "run": run_dir.name,
                         **summarise_run(episodes_df, done)})  # fmt: skip
    if not frames:
        return None
    per_episode = pd.concat(frames, ignore_index=True)
    per_episode = per_episode[["condition", "seed", *per_episode.columns[:-2]]]
    OUT.mkdir(parents=True, exist_ok=True)
    per_episode.to_csv(OUT / f"{experiment.name}_episodes.csv", index=False)
    summary = pd.DataFrame(rows)
    summary.to_csv(OUT / f"{experiment.name}_runs.csv", index=False, float_format="%.4g")
    plot_conditions(per_episode, OUT / f"{experiment.name}.png", title=experiment.title)
    return write_table(experiment.name, summary)


def condition_table(summary: pd.DataFrame) -> pd.DataFrame:
    """Per condition: seeds solved, median steps to solve, stability after, cost per step."""
    grouped = summary.groupby("condition", sort=False)
    table = pd.DataFrame(
        {
            "seeds": grouped.size(),
            "solved": grouped["solved"].sum(),
            "median steps to solve": grouped["solve_step"].median(),
            "median episodes to solve": grouped["solve_episode"].median(),
            "share of 500s after solving": grouped["max_score_fraction_after_solve"].mean(),
            "mean length after solving": grouped["mean_length_after_solve"].mean(),
            "mean of the last 20": grouped["mean_length_last_20"].mean(),
            "wall us per env step (shared machine)": grouped["us_per_step"].mean(),
            "its sd": grouped["us_per_step"].std(),
        }
    )
    return table.reset_index()


def write_table(name: str, summary: pd.DataFrame) -> pd.DataFrame:
    """Write ``<name>_summary.csv`` and print it."""
    table = condition_table(summary)
    table.to_csv(OUT / f"{name}_summary.csv", index=False, float_format="%.4g")
    print(name)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"), flush=True)
    return table


def plot_conditions(
    per_episode: pd.DataFrame,
    out: Path,
    *,
    title: str,
    window: int = 10,
    panels: bool = True,
) -> Path:
    """Steps before losing per episode: mean over seeds (line), 25-75 % band, min-max band.

    Each seed's curve is first smoothed by a trailing mean of ``window`` learning episodes;
    fully random episodes are left out of the curves. Runs of a fixed step budget end after
    different numbers of episodes: curves stop at the last episode every seed reached. With at
    most ``RAW_SEEDS`` seeds each seed's unsmoothed episodes are drawn too (thin lines). One
    panel per condition when ``panels``, else all conditions on one axis.
    """
    names = list(dict.fromkeys(per_episode["condition"]))
    n = len(names) if panels else 1
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.8 * n + 0.6), sharex=True, squeeze=False)
    for i, name in enumerate(names):
        ax = axes[i if panels else 0, 0]
        curves, raws = [], []
        for _, run in per_episode[per_episode["condition"] == name].groupby("seed"):
            length = run["length"].to_numpy(dtype=float)
            length[run["random"].to_numpy(dtype=bool)] = np.nan
            raws.append(length)
            curves.append(_trailing_nanmean(length, window))
        stacked = np.stack([c[: min(len(c) for c in curves)] for c in curves])
        x = np.arange(stacked.shape[1])
        color = f"C{i}"
        ax.fill_between(x, np.nanmin(stacked, 0), np.nanmax(stacked, 0), color=color, alpha=0.12)
        ax.fill_between(x, *np.nanpercentile(stacked, [25, 75], axis=0), color=color, alpha=0.3)
        if len(raws) <= RAW_SEEDS:
            for raw in raws:
                ax.plot(raw, color=color, lw=0.6, alpha=0.35)
        seeds = f"{len(curves)} seed" + ("s" if len(curves) > 1 else "")
        ax.plot(x, np.nanmean(stacked, 0), color=color, lw=1.8, label=f"{name} (mean of {seeds})")
        ax.set_ylim(0, MAX_SCORE + 20)
        ax.set_ylabel("steps before losing")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[-1, 0].set_xlabel(
        f"training episode (trailing mean of {window}; bands: 25-75 % and min-max over seeds)"
    )
    fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _trailing_nanmean(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` values, ignoring NaNs (NaN if all are NaN)."""
    out = np.full(len(values), np.nan)
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1) : i + 1]
        if np.isfinite(chunk).any():
            out[i] = np.nanmean(chunk)
    return out


def parse_args(
    description: str, argv: Sequence[str] | None = None, *, report_only: bool = False
) -> argparse.Namespace:
    """``--seeds N`` (seeds 0..N-1), ``--steps`` (env steps per run), ``--report-only``."""
    parser = argparse.ArgumentParser(
        description=description, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, default=10, help="number of seeds (0..N-1)")
    parser.add_argument("--steps", type=int, default=STEPS, help="env steps per run")
    if report_only:
        parser.add_argument(
            "--report-only", action="store_true", help="rewrite outputs from finished runs"
        )
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.steps < 1:
        parser.error("--seeds and --steps must be >= 1")
    return args
