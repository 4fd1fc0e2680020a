"""The thesis experiments' own measures: solving (5 x 500 in a row), what follows it, and
the figures in the thesis' style, read from the experiment directory of
``examples/thesis/thesis.toml`` (trained by ``dqnlib experiment``).

The per-episode CSV, a per-run summary CSV, the table and the figure of each figure go to
``docs/experiments/``; ``examples/thesis/report.py`` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "experiments"
EXPERIMENT_FILE = Path(__file__).resolve().parent / "thesis.toml"
MAX_SCORE = 500
SOLVE_STREAK = 5
STEPS = 30_000
RAW_SEEDS = 3

#: The overrides every thesis run shares (also in thesis.toml): no greedy evaluation and no
#: early stopping, as the thesis plots training episodes.
COMMON = ("eval.every_steps=0", "early_stop.threshold=null")


@dataclass(frozen=True)
class Figure:
    """One figure: its file stem, title, and the experiment's conditions it shows (each with
    the label its curve and table row get)."""

    name: str
    title: str
    conditions: tuple[tuple[str, str], ...]


FIGURES = (
    Figure("fig2_no_stopping", "Double DQN on CartPole-v1, learning never stops (thesis Fig. 2)",
           (("uniform", "DDQN, never stops learning"),)),
    Figure("fig3_4_early_stopping",
           "Learning frozen once 500 is reached 5 times in a row (thesis Figs. 3, 4)",
           (("dqn-frozen", "DQN, frozen after 5 x 500"),
            ("ddqn-frozen", "DDQN, frozen after 5 x 500"))),
    Figure("fig5_exploration", "Exploring after the optimum is found (thesis Fig. 5)",
           (("uniform", "DDQN, never stops learning"),
            ("random-every-25", "DDQN + a random episode every 25"),
            ("eps-floor-0.1", "DDQN + epsilon floor 0.1"))),
    Figure("partitioned_memory", "Replay memories compared on CartPole-v1 (Double DQN)",
           (("uniform", "uniform"), ("prioritized", "prioritized"),
            ("failure-partition", "failure partition"),
            ("failure-partition-per", "failure partition + prioritized"))),
)  # fmt: skip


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


def summarise_run(episodes: pd.DataFrame, cost: dict) -> dict:
    """Steps to solve, stability after solving and cost of one run (``cost``: its env
    ``steps`` and ``train_seconds``)."""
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
        "steps": cost["steps"],
        "train_seconds": cost["train_seconds"],
        "us_per_step": 1e6 * cost["train_seconds"] / cost["steps"],
    }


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
