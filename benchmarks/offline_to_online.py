"""Offline-to-online: online CartPole-v1 training with the weak dataset as a partition of the
memory (the ``offline-to-online`` preset: 16 of every 64-transition batch from the dataset)
against the same preset from scratch, in env steps to the online agent's score.

The dataset is ``benchmarks/offline_learning.py``'s ``cartpole-weak`` (made here the same
way). Both variants run the CartPole-v1 default preset (dueling Double DQN) for at most
``--steps`` env steps, evaluated greedily every 1,000 steps on 10 episodes, and stop at the
first evaluation at or above the preset's early-stop threshold (475: the score the online
agent is tuned to reach); the measure is that evaluation's env step (none: not within the
budget).

    python -m benchmarks.offline_to_online --seeds 0 1 2 3 4

writes ``benchmarks/results/offline_to_online.csv`` (one row per variant and seed; rows
already there are kept) and ``offline_to_online.md``.
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path

import pandas as pd

from benchmarks.offline_learning import RECIPES, make_dataset

RESULTS = Path(__file__).resolve().parent / "results"
CSV = RESULTS / "offline_to_online.csv"
VARIANTS = ("online", "offline-to-online")
FIELDS = ["variant", "seed", "budget", "data_mean", "solved_at", "best", "train_seconds"]
STOP = ["early_stop.action=stop"]


def run_one(variant: str, seed: int, steps: int, work: Path) -> dict[str, float]:
    """One run; the env step of its first evaluation at the threshold (NaN: none), its best."""
    from dqnlib import build_trainer
    from dqnlib.presets import resolve_config
    from dqnlib.presets.offline import resolve_offline_config

    if variant == "online":
        config = resolve_config("CartPole-v1", None, seed=seed, steps=steps, overrides=STOP)
    else:
        dataset = RECIPES["cartpole-weak"].dataset_id
        config = resolve_offline_config(
            dataset, "CartPole-v1", variant, seed=seed, steps=steps, overrides=STOP
        )
    run_dir = work / f"{variant}-s{seed}"
    trainer = build_trainer(config, run_dir, progress=False)
    trainer.run()
    evals = pd.read_csv(run_dir / "eval.csv")
    hit = evals[evals.mean_return >= config.early_stop.threshold]
    return {
        "solved_at": float(hit.step.iloc[0]) if len(hit) else float("nan"),
        "best": float(evals.mean_return.max()),
        "train_seconds": trainer.state.train_seconds,
    }


def write_table(rows: list[dict[str, str]], budget: int) -> None:
    """Per variant: the median env steps to the threshold, each seed's, and how many made it."""
    frame = pd.DataFrame(rows).replace("", "nan")
    frame = frame.astype({k: float for k in FIELDS[2:]})
    seeds = " ".join(sorted({str(int(float(s))) for s in frame.seed}))
    lines = [
        "### Offline-to-online on CartPole-v1 from the weak dataset",
        "",
        f"Dataset `cartpole/weak-v0` ({RECIPES['cartpole-weak'].describe()}, mean return "
        f"{frame.data_mean.iloc[0]:.1f}). The CartPole-v1 default preset from scratch "
        "(`online`) and with the dataset as a partition taking 16 of every 64-transition "
        "batch (`offline-to-online`); env steps to the first greedy evaluation (10 episodes, "
        f"every 1,000 steps) at or above 475, within {budget:,} env steps. "
        f"`python -m benchmarks.offline_to_online --seeds {seeds}`",
        "",
        "| variant | seeds | reached 475 | median env steps to 475 | each seed's | best (mean) |",
        "|---|---|---|---|---|---|",
    ]
    for variant in VARIANTS:
        part = frame[frame.variant == variant].sort_values("seed")
        if part.empty:
            continue
        solved = part.solved_at.fillna(float("inf"))
        each = ", ".join("-" if v != v else f"{v:,.0f}" for v in part.solved_at)
        median = solved.median()
        median_cell = f"{median:,.0f}" if median != float("inf") else "not reached"
        lines.append(
            f"| {variant} | {len(part)} | {int(part.solved_at.notna().sum())} | "
            f"{median_cell} | {each} | {part.best.mean():.1f} |"
        )
    (RESULTS / "offline_to_online.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    """Make the dataset, run what the CSV lacks (seed by seed, both variants), write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    rows = list(csv.DictReader(CSV.open())) if CSV.is_file() else []
    done = {(r["variant"], int(r["seed"])) for r in rows}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        os.environ["MINARI_DATASETS_PATH"] = str(work / "datasets")
        data_mean = make_dataset(work, RECIPES["cartpole-weak"])
        for seed in args.seeds:
            for variant in VARIANTS:
                if (variant, seed) in done:
                    continue
                started = time.perf_counter()
                result = run_one(variant, seed, args.steps, work)
                row = {"variant": variant, "seed": seed, "budget": args.steps}
                row.update(data_mean=round(data_mean, 2), **result)
                rows.append({k: str(row[k]) for k in FIELDS})
                with CSV.open("w", newline="") as f:
                    writer = csv.DictWriter(f, FIELDS)
                    writer.writeheader()
                    writer.writerows(rows)
                write_table(rows, args.steps)
                print(variant, seed, result, f"{time.perf_counter() - started:.0f} s", flush=True)
    write_table(rows, args.steps)


if __name__ == "__main__":
    main()
