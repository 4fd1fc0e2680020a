"""Comparing the conditions of experiments: curves by env step with bands over seeds, and a
table of final return, area under the evaluation curve and steps to a threshold, each as IQM
and mean with stratified-bootstrap 95% confidence intervals (``dqnlib compare``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from dqnlib.experiments import curves as learning_curves
from dqnlib.experiments import stats
from dqnlib.experiments.compare_figures import plot_curves, plot_profiles
from dqnlib.experiments.runner import is_finished, load_experiment, run_dir_of
from dqnlib.experiments.spec import ExperimentError
from dqnlib.run.resume import load_config
from dqnlib.visual.plots import load_run, moving_average

Axis = Literal["step", "episode"]

FEW_RUNS = 10
"""Below this many runs a condition's IQM and bootstrap intervals say little (with 3 seeds
the IQM is the mean and the interval the range)."""
FEW_RUNS_NOTE = "n={n} < 10: IQM and intervals rest on few runs"


def _last_per_x(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The last point of each x (episodes of several envs can end on one step; several
    evaluations can fall in one episode), so that x strictly increases."""
    last = len(x) - 1 - np.unique(x[::-1], return_index=True)[1]
    return x[last].astype(float), y[last].astype(float)


@dataclass
class RunData:
    """The logs of one finished run.

    Args:
        env_id: The environment id.
        condition: The condition's label.
        seed: The run's seed.
        budget: The run's ``train.total_steps``.
        episodes: Its episodes.csv.
        evals: Its eval.csv, or None without evaluations.
    """

    env_id: str
    condition: str
    seed: int
    budget: int
    episodes: pd.DataFrame
    evals: pd.DataFrame | None

    def curve(self, kind: str, axis: Axis, window: int) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the training curve (trailing mean of ``window`` episodes) or of the
        greedy evaluations, against env step or episode index.

        Args:
            kind: "train" (episodes) or "eval" (evaluations; needs ``evals``).
            axis: "step" (env step) or "episode" (training episode index).
            window: The training curve's trailing-mean window, in episodes.

        Returns:
            x (strictly increasing) and y, float arrays.
        """
        steps = self.episodes["step"].to_numpy()
        if kind == "train":
            y = moving_average(self.episodes["episode_return"].to_numpy(), window)
            return _last_per_x(steps if axis == "step" else np.arange(len(y)), y)
        x, y = _last_per_x(self._eval_x(axis), self.evals["mean_return"].to_numpy(dtype=float))
        end = self._end(axis)
        if x[-1] < end:  # carried forward: a run that ended past its last evaluation
            x, y = np.append(x, end), np.append(y, y[-1])
        return x, y

    def last_evaluated(self, axis: Axis) -> float:
        """Where the run was last evaluated (its evaluation curve goes on from there to its
        end with that value: ``curve``).

        Args:
            axis: "step" or "episode".
        """
        return float(self._eval_x(axis)[-1])

    def _eval_x(self, axis: Axis) -> np.ndarray:
        assert self.evals is not None
        at = self.evals["step"].to_numpy()
        return at if axis == "step" else np.searchsorted(self.episodes["step"].to_numpy(), at)

    def _end(self, axis: Axis) -> float:
        """The run's last env step (or episode index) with anything logged."""
        if axis == "episode":
            return float(len(self.episodes) - 1)
        last = self.episodes["step"].iloc[-1] if len(self.episodes) else 0
        return float(max(last, self.evals["step"].iloc[-1] if self.evals is not None else 0))

    def final_return(self, window: int) -> float:
        """The last evaluation's mean return (no evaluations: the last ``window`` episodes').

        Args:
            window: The episodes averaged without evaluations.
        """
        if self.evals is not None:
            return float(self.evals["mean_return"].iloc[-1])
        return float(self.episodes["episode_return"].iloc[-window:].mean())


@dataclass
class Comparison:
    """What ``compare`` found and wrote.

    Args:
        table: ``summary_table``'s table.
        curves: ``curve_table``'s table.
        files: The files written.
        left_out: Runs not finished yet, not compared.
    """

    table: pd.DataFrame
    curves: pd.DataFrame
    files: list[Path] = field(default_factory=list)
    left_out: list[str] = field(default_factory=list)
    """Runs not finished yet, not compared."""


def collect(exp_dirs: Sequence[str | Path]) -> tuple[list[RunData], list[str]]:
    """The finished runs of every experiment directory, and the keys of unfinished ones.

    A condition name used by two experiments is labelled ``EXPERIMENT/CONDITION``.

    Args:
        exp_dirs: Experiment directories.

    Returns:
        The finished runs' data, and the unfinished (or episode-less) runs' keys.

    Raises:
        ExperimentError: If a directory is no experiment directory.
    """
    specs = [(Path(d), load_experiment(d)) for d in exp_dirs]
    seen: dict[str, int] = {}
    for _, spec in specs:
        for condition in spec.conditions:
            seen[condition.name] = seen.get(condition.name, 0) + 1
    runs, left_out = [], []
    for exp_dir, spec in specs:
        for run in spec.runs():
            run_dir = run_dir_of(exp_dir, run)
            name = run.condition.name
            label = f"{spec.name}/{name}" if seen[name] > 1 else name
            if not is_finished(run_dir):
                left_out.append(f"{exp_dir}/{run.key}")
                continue
            episodes, evals = load_run(run_dir)
            if episodes.empty:
                left_out.append(f"{exp_dir}/{run.key} (no episode finished)")
                continue
            budget = load_config(run_dir).train.total_steps
            evals = evals if evals is not None and not evals.empty else None
            runs.append(RunData(run.env_id, label, run.seed, budget, episodes, evals))
    return runs, left_out


def format_number(value: float) -> str:
    """4 significant digits, without an exponent for step counts.

    Args:
        value: The number.
    """
    return f"{value:.0f}" if abs(value) >= 10_000 else f"{value:.4g}"


def default_threshold(env_id: str) -> float | None:
    """The env's registered ``reward_threshold`` (CartPole-v1: 475), if it has one.

    Args:
        env_id: A gymnasium environment id.

    Returns:
        The threshold, or None (also for an id gymnasium does not know).
    """
    import gymnasium as gym

    try:
        return gym.spec(env_id).reward_threshold
    except gym.error.Error:
        return None


def _per_run_scores(run: RunData, threshold: float | None, window: int) -> dict[str, float]:
    kind = "eval" if run.evals is not None else "train"
    x, y = run.curve(kind, "step", window)
    scores = {
        "final return": run.final_return(window),
        "area": learning_curves.normalised_area(x, y),
    }
    if threshold is not None:
        step, reached = learning_curves.steps_to_threshold(x, y, threshold, run.budget)
        scores["steps to threshold"], scores["reached"] = step, float(reached)
    return scores


def summary_table(
    runs: Sequence[RunData],
    *,
    threshold: float | None = None,
    window: int = 20,
    reps: int = 2000,
    seed: int = 0,
) -> pd.DataFrame:
    """One row per (env, condition): IQM and mean of each score with 95% stratified-bootstrap
    CIs over seeds. A run that never reaches ``threshold`` counts at its budget (censored).

    Args:
        runs: The runs (``collect``).
        threshold: The return for "steps to threshold"; None: each env's registered threshold (none:
            no such column).
        window: Episodes averaged for a run without evaluations.
        reps: Bootstrap replicates.
        seed: The bootstrap's seed.

    Returns:
        The table.
    """
    rows = []
    envs = list(dict.fromkeys(r.env_id for r in runs))
    for env_id in envs:
        limit = threshold if threshold is not None else default_threshold(env_id)
        for condition in dict.fromkeys(r.condition for r in runs if r.env_id == env_id):
            group = [r for r in runs if r.env_id == env_id and r.condition == condition]
            scores = pd.DataFrame([_per_run_scores(r, limit, window) for r in group])
            row: dict[str, object] = {
                "env": env_id,
                "condition": condition,
                "runs": len(group),
                "evaluated": group[0].evals is not None,
            }
            for name in ("final return", "area", "steps to threshold"):
                if name not in scores:
                    continue
                values = [scores[name].to_numpy(dtype=float)]
                for statistic in ("iqm", "mean"):
                    point, low, high = stats.interval_estimate(
                        values, stats.STATISTICS[statistic], reps=reps, seed=seed
                    )
                    row[f"{name} {statistic}"] = point
                    row[f"{name} {statistic} ci"] = f"[{format_number(low)}, {format_number(high)}]"
            if "reached" in scores:
                row["threshold"] = limit
                row["reached threshold"] = f"{int(scores['reached'].sum())}/{len(group)}"
            if len(group) < FEW_RUNS:
                row["note"] = FEW_RUNS_NOTE.format(n=len(group))
            rows.append(row)
    return pd.DataFrame(rows)


def curve_table(
    runs: Sequence[RunData],
    *,
    axis: Axis = "step",
    band: str = "iqr",
    window: int = 20,
    points: int = 100,
    seed: int = 0,
) -> pd.DataFrame:
    """Long table of the curves on a common grid: env, condition, curve (train or eval), x,
    centre, low, high, runs (how many runs have a value there: interpolation never
    extrapolates past a run's first or last point) and carried (how many of them hold their
    last evaluation there, past where they were last evaluated, up to their end).

    Args:
        runs: The runs (``collect``).
        axis: "step" or "episode".
        band: "iqr", "minmax" or "ci" (see ``dqnlib.experiments.curves.band``).
        window: The training curve's trailing-mean window, in episodes.
        points: Grid intervals per env (``points + 1`` grid points from 0 to the largest budget or
            episode count).
        seed: The "ci" band's bootstrap seed.

    Returns:
        The long table.
    """
    frames = []
    for env_id in dict.fromkeys(r.env_id for r in runs):
        in_env = [r for r in runs if r.env_id == env_id]
        end = max(r.budget if axis == "step" else len(r.episodes) for r in in_env)
        grid = np.linspace(0, end, points + 1)
        for condition in dict.fromkeys(r.condition for r in in_env):
            group = [r for r in in_env if r.condition == condition]
            for kind in ("train", "eval"):
                if kind == "eval" and any(r.evals is None for r in group):
                    continue
                curves = np.stack(
                    [learning_curves.to_grid(*r.curve(kind, axis, window), grid) for r in group]
                )
                carried = np.zeros(len(grid), dtype=int)
                if kind == "eval":
                    for run, curve in zip(group, curves, strict=True):
                        carried += np.isfinite(curve) & (grid > run.last_evaluated(axis))
                centre, low, high = learning_curves.band(curves, band, seed=seed)
                frames.append(
                    pd.DataFrame(
                        {
                            "env": env_id,
                            "condition": condition,
                            "curve": kind,
                            "x": grid,
                            "centre": centre,
                            "low": low,
                            "high": high,
                            "runs": np.isfinite(curves).sum(0),
                            "carried": carried,
                        }
                    )
                )
    return pd.concat(frames, ignore_index=True)


def compare(
    exp_dirs: Sequence[str | Path],
    *,
    out: str | Path | None = None,
    axis: Axis = "step",
    band: str = "iqr",
    threshold: float | None = None,
    window: int = 20,
    points: int = 100,
    reps: int = 2000,
    seed: int = 0,
) -> Comparison:
    """Compare every condition of ``exp_dirs`` (finished runs only) and write
    ``compare_table.csv``, ``compare_curves.csv``, ``compare_curves.png`` and
    ``compare_profile.png`` to ``out`` (default: the first experiment directory).

    Args:
        exp_dirs: Experiment directories (at least one).
        out: Where the files go; None: the first experiment directory.
        axis: The curves' x axis, "step" or "episode".
        band: The band over seeds, "iqr", "minmax" or "ci".
        threshold: The return for "steps to threshold"; None: each env's registered threshold.
        window: The training curve's trailing-mean window, in episodes.
        points: Grid intervals of the curves.
        reps: Bootstrap replicates of the table's intervals.
        seed: The bootstrap's seed.

    Returns:
        The tables, the files written and the runs left out.

    Raises:
        ExperimentError: If ``exp_dirs`` is empty, ``axis`` or ``band`` is unknown, or no run has
            finished.
    """
    if not exp_dirs:
        raise ExperimentError("compare needs at least one experiment directory")
    if axis not in ("step", "episode"):
        raise ExperimentError(f"axis must be 'step' or 'episode', got {axis!r}")
    if band not in ("iqr", "minmax", "ci"):
        raise ExperimentError(f"band must be one of iqr, minmax, ci, got {band!r}")
    runs, left_out = collect(exp_dirs)
    if not runs:
        raise ExperimentError(f"no finished run in {', '.join(map(str, exp_dirs))} to compare")
    table = summary_table(runs, threshold=threshold, window=window, reps=reps, seed=seed)
    curves = curve_table(runs, axis=axis, band=band, window=window, points=points, seed=seed)
    out = Path(out) if out is not None else Path(exp_dirs[0])
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "compare_table.csv", out / "compare_curves.csv"]
    table.to_csv(files[0], index=False, float_format="%.6g")
    curves.to_csv(files[1], index=False, float_format="%.6g")
    files.append(
        plot_curves(curves, out / "compare_curves.png", axis=axis, band=band, window=window)
    )
    files.append(plot_profiles(runs, out / "compare_profile.png", window=window, seed=seed))
    return Comparison(table, curves, files, left_out)
