"""Offline DQN on a weak CartPole dataset: every offline preset at its defaults, several seeds.

The dataset's recipe: the CartPole-v1 preset trained online for 3,000 env steps (seed 0; a
poor policy), recorded with ``dqnlib dataset`` for 300 episodes at epsilon 0.6 (seed 0):
most actions random. Each preset then trains for 20,000 gradient steps, evaluated greedily
every 1,000 steps on 10 episodes.

    python -m benchmarks.offline_cartpole --seeds 0 1 --presets dqn bc cql bcq rem

writes ``benchmarks/results/offline_cartpole.csv`` (one row per preset and seed) and
``offline_cartpole.md`` (the table per preset). Runs already in the CSV are kept (the script
resumes where it stopped).
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).resolve().parent / "results"
CSV = RESULTS / "offline_cartpole.csv"
DATASET = "cartpole/weak-v0"
PRESETS = ("dqn", "bc", "cql", "qr-cql", "bcq", "rem")
FIELDS = [
    "preset", "seed", "steps", "data_mean", "final", "last5", "best", "updates_per_s",
]  # fmt: skip


def make_dataset(work: Path) -> float:
    """Train the poor policy and record the dataset; its mean return."""
    from dqnlib import build_trainer
    from dqnlib.offline.record import record_policy
    from dqnlib.presets import resolve_config

    config = resolve_config("CartPole-v1", None, seed=0, steps=3000)
    build_trainer(config, work / "poor", progress=False).run()
    recording = record_policy(work / "poor", DATASET, episodes=300, epsilon=0.6, seed=0)
    return recording.mean_return


def run_one(preset: str, seed: int, steps: int, work: Path) -> dict[str, float]:
    """One offline run at the preset's defaults; its evaluation summary."""
    from dqnlib import build_trainer
    from dqnlib.presets.offline import resolve_offline_config

    config = resolve_offline_config(DATASET, "CartPole-v1", preset, seed=seed, steps=steps)
    run_dir = work / f"{preset}-s{seed}"
    trainer = build_trainer(config, run_dir, progress=False)
    trainer.run()
    evals = pd.read_csv(run_dir / "eval.csv")
    evals = evals[evals.step % 1000 == 0]
    return {
        "final": float(evals.mean_return.iloc[-1]),
        "last5": float(evals.mean_return.iloc[-5:].mean()),
        "best": float(evals.mean_return.max()),
        "updates_per_s": steps / trainer.state.train_seconds,
    }


def _cell(values: pd.Series) -> str:
    return f"{values.mean():.1f} ({values.min():.1f}-{values.max():.1f})"


def write_table(rows: list[dict[str, str]]) -> None:
    """The markdown summary: mean and range over seeds per preset."""
    frame = pd.DataFrame(rows).astype({k: float for k in FIELDS[2:]})
    seeds = " ".join(sorted({str(int(float(s))) for s in frame.seed}))
    presets = " ".join(p for p in PRESETS if p in set(frame.preset))
    data_mean = frame.data_mean.iloc[0]
    lines = [
        "### Offline DQN on a weak CartPole dataset",
        "",
        f"Dataset `{DATASET}`: the CartPole-v1 preset after 3,000 env steps, 300 episodes at "
        f"epsilon 0.6, mean return {data_mean:.1f}. Every preset at its defaults for "
        f"{int(frame.steps.iloc[0]):,} gradient steps; greedy evaluation of 10 episodes every "
        "1,000 steps; mean over seeds (min-max). "
        f"`python -m benchmarks.offline_cartpole --seeds {seeds} --presets {presets}`",
        "",
        "| preset | seeds | final | mean of the last 5 evaluations | best | x data mean "
        "(last 5) | gradient steps/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for preset in PRESETS:
        part = frame[frame.preset == preset]
        if part.empty:
            continue
        final, last5, best = (_cell(part[c]) for c in ("final", "last5", "best"))
        lines.append(
            f"| {preset} | {len(part)} | {final} | {last5} | {best} | "
            f"{part.last5.mean() / data_mean:.2f} | {part.updates_per_s.mean():.0f} |"
        )
    (RESULTS / "offline_cartpole.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    """Make the dataset, run what the CSV lacks, write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--presets", nargs="+", default=list(PRESETS))
    args = parser.parse_args()
    rows = list(csv.DictReader(CSV.open())) if CSV.is_file() else []
    done = {(r["preset"], int(r["seed"])) for r in rows}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        os.environ["MINARI_DATASETS_PATH"] = str(work / "datasets")
        data_mean = make_dataset(work)
        for seed in args.seeds:
            for preset in args.presets:
                if (preset, seed) in done:
                    continue
                started = time.perf_counter()
                result = run_one(preset, seed, args.steps, work)
                row = {"preset": preset, "seed": seed, "steps": args.steps}
                row.update(
                    data_mean=round(data_mean, 2), **{k: round(v, 2) for k, v in result.items()}
                )
                rows.append({k: str(v) for k, v in row.items()})
                with CSV.open("w", newline="") as f:
                    writer = csv.DictWriter(f, FIELDS)
                    writer.writeheader()
                    writer.writerows(rows)
                print(preset, seed, result, f"{time.perf_counter() - started:.0f} s", flush=True)
    write_table(rows)
    print(
        np.round(
            pd.DataFrame(rows).groupby("preset").last5.apply(lambda s: s.astype(float).mean()), 1
        )
    )


if __name__ == "__main__":
    main()
