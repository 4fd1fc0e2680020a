"""The figures of ``dqnlib compare``: each condition's curves over seeds (solid where every
run has a value, dashed over the runs that go on, dotted where a run's last evaluation is
carried to its end) and performance profiles of the final return."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import pandas as pd

from dqnlib.experiments import stats

if TYPE_CHECKING:
    from dqnlib.experiments.compare import RunData

Axis = Literal["step", "episode"]


def segments(line: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A condition's curve (``curve_table`` rows of one env, condition and kind) as the part
    where every run has a value, and the part after it where fewer do (runs that stopped
    early: the divergence guard, an early stop); either may be empty.

    Args:
        line: The rows, in grid order.

    Returns:
        (every run, fewer runs after the last point every run reached).
    """
    runs = line["runs"].to_numpy()
    most = runs.max() if len(runs) else 0
    if most == 0:
        return line.iloc[:0], line.iloc[:0]
    last = int(np.flatnonzero(runs == most)[-1])
    going_on = (runs[last + 1 :] > 0) & (runs[last + 1 :] < most)
    stretch = len(going_on) if going_on.all() else int(np.argmin(going_on))
    # the dashed part starts at the last full point, so that it joins the solid one
    fewer = line.iloc[last : last + 1 + stretch] if stretch else line.iloc[:0]
    return line[runs == most], fewer


# The curves are 880 px wide (8 in at 110 dpi), the docs show them at about 690 px: 9 pt text
# is 10.7 px there, and no text is under 9 px.
WIDTH_IN, DPI, TEXT_PT = 8.0, 110, 9


def _thousands(value: float, _position: int) -> str:
    """An env-step tick as 20k, so that six ticks fit a narrow panel."""
    return f"{value / 1000:g}k" if value else "0"


def plot_curves(curves: pd.DataFrame, out: Path, *, axis: Axis, band: str, window: int) -> Path:
    """One row per env; training episodes on the left, greedy evaluations on the right.
    A curve is solid where every run of its condition has a value and dashed after that,
    over the runs that go on (the legend says how many), dotted where a run's last
    evaluation is carried to its end (the caption above says so).

    Args:
        curves: ``curve_table``'s table.
        out: The PNG to write.
        axis: The x axis the curves use, "step" or "episode".
        band: The band the curves hold, "iqr", "minmax" or "ci" (for the caption).
        window: The training curve's window (for the title).

    Returns:
        ``out``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    envs = list(dict.fromkeys(curves["env"]))
    fig, axes = plt.subplots(len(envs), 2, figsize=(WIDTH_IN, 3.4 * len(envs)), squeeze=False)
    names = list(dict.fromkeys(curves["condition"]))
    dotted = False
    bands = {"iqr": "25-75 %", "minmax": "min-max", "ci": "95% bootstrap CI of the mean"}
    for row, env_id in enumerate(envs):
        for col, kind in enumerate(("train", "eval")):
            ax = axes[row, col]
            part = curves[(curves["env"] == env_id) & (curves["curve"] == kind)]
            for name, line in part.groupby("condition", sort=False):
                full, fewer = segments(line)
                color = f"C{names.index(name) % 10}"
                label = f"{name} ({int(line['runs'].max())} runs"
                if not fewer.empty:
                    label += f"; {int(fewer['runs'].min())} to the end"
                carried = line["carried"].to_numpy() > 0 if "carried" in line else None
                if carried is not None and carried.any():
                    dotted = True
                ax.plot(full["x"], full["centre"], color=color, lw=1.8, label=label + ")")
                if carried is not None and carried.any():
                    held = line[carried | np.roll(carried, -1)]  # joined to the point before
                    ax.plot(held["x"], held["centre"], color="white", lw=1.0, ls=":")
                ax.fill_between(full["x"], full["low"], full["high"], color=color, alpha=0.2)
                if not fewer.empty:
                    ax.plot(fewer["x"], fewer["centre"], color=color, lw=1.4, ls="--")
                    ax.fill_between(
                        fewer["x"], fewer["low"], fewer["high"], color=color, alpha=0.08
                    )
            train = f"training, trailing mean of {window}"
            what = train if kind == "train" else "greedy evaluations"
            ax.set_title(f"{env_id}: {what}", fontsize=TEXT_PT + 1)
            ax.set_xlabel("env step" if axis == "step" else "training episode", fontsize=TEXT_PT)
            ax.set_ylabel("return", fontsize=TEXT_PT)
            ax.tick_params(labelsize=TEXT_PT)
            if axis == "step":
                ax.xaxis.set_major_formatter(FuncFormatter(_thousands))
            ax.grid(alpha=0.3)
            if not part.empty:
                ax.legend(fontsize=TEXT_PT, loc="best")
            else:
                ax.text(0.5, 0.5, "no evaluations logged", ha="center", transform=ax.transAxes)
    centre = "median" if band == "iqr" else "mean"
    caption = f"line: {centre} over seeds; band: {bands[band]}; dashed: fewer runs go on"
    if dotted:
        caption += "; dotted: a run's last evaluation carried to its end"
    fig.suptitle(caption, fontsize=TEXT_PT)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out


def plot_profiles(runs: Sequence[RunData], out: Path, *, window: int, seed: int = 0) -> Path:
    """Performance profiles of the final return: the fraction of runs scoring above tau, with
    a 95% stratified-bootstrap band, one panel per env.

    Args:
        runs: The runs (``collect``).
        out: The PNG to write.
        window: Episodes averaged for a run without evaluations.
        seed: The bootstrap's seed.

    Returns:
        ``out``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(dict.fromkeys(r.env_id for r in runs))
    fig, axes = plt.subplots(1, len(envs), figsize=(5.5 * len(envs), 3.8), squeeze=False)
    names = list(dict.fromkeys(r.condition for r in runs))
    for col, env_id in enumerate(envs):
        ax = axes[0, col]
        finals = {
            name: np.array(
                [r.final_return(window) for r in runs if r.env_id == env_id and r.condition == name]
            )
            for name in names
        }
        finals = {k: v for k, v in finals.items() if len(v)}
        every = np.concatenate(list(finals.values()))
        taus = np.linspace(every.min(), every.max(), 101) if np.ptp(every) else every[:1]
        for name, values in finals.items():
            profile, low, high = stats.performance_profile_ci([values], taus, seed=seed)
            color = f"C{names.index(name) % 10}"
            ax.plot(taus, profile, color=color, lw=1.8, label=f"{name} ({len(values)} runs)")
            ax.fill_between(taus, low, high, color=color, alpha=0.2)
        ax.set_title(f"{env_id}: performance profile", fontsize=TEXT_PT + 1)
        ax.set_xlabel("final return tau")
        ax.set_ylabel("fraction of runs > tau")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=TEXT_PT)
        ax.legend(fontsize=TEXT_PT)
    fig.tight_layout()
    fig.savefig(out, dpi=DPI)
    plt.close(fig)
    return out
