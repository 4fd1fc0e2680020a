"""Figures of runs in the thesis' style: score per episode, its moving average, eval points."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd


def load_run(run_dir: str | Path) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """``episodes.csv`` and, if present, ``eval.csv`` of a run directory.

    The return column is ``episode_return``; a run of dqnlib 0.1.0 named it ``return``, which
    is read under the new name.

    Args:
        run_dir: The run directory.

    Returns:
        The episodes, and the evaluations (None without a non-empty eval.csv).

    Raises:
        FileNotFoundError: If there is no episodes.csv.
        ValueError: If episodes.csv is empty or has no return column.
    """
    run_dir = Path(run_dir)
    episodes_path = run_dir / "episodes.csv"
    if not episodes_path.is_file():
        raise FileNotFoundError(f"{run_dir} has no episodes.csv: is it a dqnlib run directory?")
    try:
        episodes = pd.read_csv(episodes_path)
    except pd.errors.EmptyDataError:
        raise ValueError(f"{episodes_path} is empty") from None
    episodes = episodes.rename(columns={"return": "episode_return"})
    if "episode_return" not in episodes.columns:
        raise ValueError(f"{episodes_path} has no episode_return column")
    eval_path = run_dir / "eval.csv"
    evals = pd.read_csv(eval_path) if eval_path.is_file() and eval_path.stat().st_size else None
    return episodes, evals


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` values (shorter at the start).

    Args:
        values: The values, 1-D.
        window: The most values averaged (>= 1).

    Returns:
        float array, ``values``' length.

    Raises:
        ValueError: If ``window`` < 1.
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    cumsum = np.cumsum(np.insert(np.asarray(values, dtype=float), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (cumsum[idx] - cumsum[lo]) / (idx - lo)


def plot_runs(
    run_dirs: Sequence[str | Path],
    out: str | Path,
    *,
    window: int = 20,
    title: str | None = None,
    ylabel: str = "episode return",
    by: Literal["step", "episode"] = "step",
) -> Path:
    """Plot one run (per-episode score + moving average) or several (mean and min-max band),
    against env steps (``by="episode"``: the training episode), with the greedy evaluations.

    Several runs are drawn where all of them have data (up to the shortest run); for seeds
    and conditions compared with confidence intervals, see ``dqnlib.experiments.compare``.
    Returns the path written: ``out`` with ``.png`` appended when it has no suffix.

    Args:
        run_dirs: One or more run directories.
        out: The figure's path (``.png`` added when it has no suffix; parents created).
        window: The moving average's window, in episodes.
        title: The figure's title; None: the run directories' names.
        ylabel: The y axis label.
        by: The x axis: "step" (the env step an episode ended at) or "episode".

    Returns:
        The path written.

    Raises:
        ValueError: If ``run_dirs`` is empty, ``window`` < 1, ``by`` is unknown, or a run's
            episodes.csv is empty or malformed.
        FileNotFoundError: If a run has no episodes.csv.
    """
    if not run_dirs:
        raise ValueError("plot_runs needs at least one run directory")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    if by not in ("step", "episode"):
        raise ValueError(f"by must be 'step' or 'episode', got {by!r}")
    out = Path(out)
    if not out.suffix:
        out = out.with_name(f"{out.name}.png")
    runs = [load_run(d) for d in run_dirs]
    import matplotlib  # here, not at import: the command line starts 0.9 s faster without it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))

    def x_of(episodes: pd.DataFrame) -> np.ndarray:
        return episodes["step" if by == "step" else "episode"].to_numpy(dtype=float)

    if len(runs) == 1:
        episodes, _ = runs[0]
        ret = episodes["episode_return"].to_numpy()
        ax.plot(x_of(episodes), ret, lw=0.8, alpha=0.5, label="score per episode")
        ax.plot(x_of(episodes), moving_average(ret, window), lw=2, label=f"mean of {window}")
        end = x_of(episodes)[-1]
    else:
        end = min(x_of(e)[-1] for e, _ in runs)
        x = np.linspace(max(x_of(e)[0] for e, _ in runs), end, 200)
        stacked = np.stack(
            [
                np.interp(x, x_of(e), moving_average(e["episode_return"].to_numpy(), window))
                for e, _ in runs
            ]
        )
        ax.plot(x, stacked.mean(0), lw=2, label=f"mean over {len(runs)} runs (window {window})")
        ax.fill_between(x, stacked.min(0), stacked.max(0), alpha=0.25, label="min-max across runs")
    labelled = False
    for episodes, evals in runs:
        if evals is None or evals.empty:
            continue
        at = evals["step"].to_numpy(dtype=float)
        if by == "episode":
            at = np.searchsorted(episodes["step"].to_numpy(), at).astype(float)
        inside = at <= end  # several runs: drawn up to the shortest one
        label = None if labelled else "greedy evaluation"
        ax.scatter(
            at[inside],
            evals["mean_return"].to_numpy()[inside],
            marker="x",
            s=18,
            color="black",
            zorder=3,
            label=label,
        )
        labelled = True
    ax.set_xlabel("env step" if by == "step" else "training episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title or ", ".join(Path(d).name for d in run_dirs)[:80])
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=120)
    finally:
        plt.close(fig)
    return out
