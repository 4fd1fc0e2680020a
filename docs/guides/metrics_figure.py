"""The metrics guide's figure: a healthy CartPole run beside one built to diverge.

    python docs/guides/metrics_figure.py            # about 2 minutes on 2 cores

Trains three runs into a temporary directory (the healthy `dueling-ddqn` preset; the same env
with settings that make Q-learning diverge and the guard off; the same with the guard on),
then writes `docs/img/metrics_healthy_vs_diverging.png` and `docs/guides/metrics_runs.csv`
(one row per run: the numbers the guide quotes).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.ticker import FuncFormatter

from dqnlib.cli import main

HERE = Path(__file__).resolve().parent
DIVERGING = [
    "agent.lr=0.01",
    "returns.gamma=0.999",
    "agent.grad_clip_norm=null",
    "agent.rule.args.loss=mse",
    "agent.target_update_period=1",
    "early_stop.threshold=null",
]
RUNS = {
    "healthy": ("dueling-ddqn", "20000", ["early_stop.threshold=null"]),
    "diverging, guard off": ("dqn", "15000", [*DIVERGING, "divergence.action=off"]),
    "diverging, guard on": ("dqn", "15000", DIVERGING),
}


def train(name: str, root: Path) -> Path:
    """Train run `name` of `RUNS` (seed 0) under `root`; its run directory."""
    preset, steps, sets = RUNS[name]
    run_dir = root / name.replace(", ", "-").replace(" ", "-")
    argv = ["train", "CartPole-v1", "--preset", preset, "--seed", "0", "--steps", steps]
    argv += [arg for s in sets for arg in ("--set", s)]
    main([*argv, "--run-dir", str(run_dir), "--no-progress"])
    return run_dir


def summary(run_dir: Path) -> dict[str, object]:
    """The figures the guide quotes for one run (its directory's name is the row key)."""
    updates = pd.read_csv(run_dir / "updates.csv")
    evals = pd.read_csv(run_dir / "eval.csv")
    events_file = run_dir / "events.csv"
    events = pd.read_csv(events_file) if events_file.is_file() else pd.DataFrame()
    stop = events[events["kind"] == "divergence"] if "kind" in events else events
    return {
        "run": run_dir.name,
        "updates": int(updates["update"].iloc[-1]),
        "last_step": int(updates["step"].iloc[-1]),
        "q_max_abs_last": float(updates["q_max_abs"].iloc[-1]),
        "loss_last": float(updates["loss"].iloc[-1]),
        "td_error_last": float(updates["td_error_mean_abs"].iloc[-1]),
        "best_eval": float(evals["mean_return"].max()) if len(evals) else float("nan"),
        "last_eval": float(evals["mean_return"].iloc[-1]) if len(evals) else float("nan"),
        "guard_stop_step": int(stop["step"].iloc[0]) if len(stop) else -1,
    }


def plot(run_dirs: dict[str, Path], path: Path) -> None:
    """Four panels: max |Q|, loss, mean |TD error|, greedy evaluation return. 880 px wide
    (8 in at 110 dpi), shown at about 690 px on the page: its 9 pt text is 10.7 px there."""
    with plt.rc_context({"font.size": 9}):
        fig, axes = plt.subplots(2, 2, figsize=(8, 5.6), sharex=True)
        panels = [
            ("q_max_abs", "max |Q| in the batch", True),
            ("loss", "loss", True),
            ("td_error_mean_abs", "mean |TD error|", True),
        ]
        for name, run_dir in run_dirs.items():
            updates = pd.read_csv(run_dir / "updates.csv")
            for ax, (column, title, log) in zip(axes.flat, panels, strict=False):
                ax.plot(updates["step"], updates[column], label=name)
                ax.set_title(title)
                ax.set_yscale("log" if log else "linear")
            evals = pd.read_csv(run_dir / "eval.csv")
            axes[1, 1].plot(evals["step"], evals["mean_return"], marker="o", ms=3, label=name)
        axes[0, 0].axhline(2 / (1 - 0.999), color="grey", ls=":", lw=1)
        axes[0, 0].text(0, 2 / (1 - 0.999) * 1.3, "guard bound, gamma 0.999")
        axes[1, 1].set_title("greedy evaluation return")
        for ax in axes[1]:
            ax.set_xlabel("env step")
            ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
        axes[0, 0].legend(loc="lower right")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def run() -> None:
    """Train the runs, write the figure and the summary table."""
    with tempfile.TemporaryDirectory() as tmp:
        run_dirs = {name: train(name, Path(tmp)) for name in RUNS}
        plot(run_dirs, HERE.parent / "img" / "metrics_healthy_vs_diverging.png")
        rows = [summary(run_dir) for run_dir in run_dirs.values()]
    pd.DataFrame(rows).to_csv(HERE / "metrics_runs.csv", index=False)


if __name__ == "__main__":
    run()
