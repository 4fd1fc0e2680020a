"""Dueling DDQN with and without the thesis' death partition on MinAtar SpaceInvaders.

Each (variant, seed) run trains with `dqnlib.builders` from the env's preset (`dueling-ddqn`
or `dueling-ddqn-death`, plus the `--set` overrides given to both), records the game score
(`info["raw_reward"]`, not the +1/-1 training reward) of every training episode, and ends
with a greedy evaluation on the raw-score env. Curves are the mean score of the episodes
that ended in each window of `--window` env steps, averaged over seeds.

Full protocol, the preset's own settings (one update per step; about 4 h on 2 idle cores):
    python -m benchmarks.minatar --steps 500000 --seeds 3 --jobs 2
The budgets reported in benchmarks/results/minatar.md (the `--fast` settings; 150k steps take
about 65 min on 2 cores):
    python -m benchmarks.minatar --steps 150000 --seeds 3 --jobs 2 --fast --tag 150k
    python -m benchmarks.minatar --steps 75000 --seeds 3 --jobs 2 --fast --tag 75k
Writes benchmarks/results/minatar[_TAG]_episodes.csv (every episode), _curve.csv (window
means per variant and seed, and their seed mean), _summary.csv and a plot _curve.png.
Each finished run is also kept as minatar[_TAG]_runs/VARIANT_seedN.json the moment it ends;
rerunning the same command skips the runs found there, so a long study survives a stop.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

ENV_ID = "MinAtar/SpaceInvaders-v1"
VARIANTS = {"dueling-ddqn": "dueling-ddqn", "dueling-ddqn-death": "dueling-ddqn-death"}
RESULTS = Path(__file__).parent / "results"
#: The CI learning test's settings: learn within tens of thousands of steps (see --fast).
FAST = (
    "agent.lr=0.001",
    "agent.target_update_period=250",
    "returns.n_step=3",
    "exploration.eps_steps=10000",
    "exploration.eps_end=0.05",
    "train.learning_starts=1000",
    "train.train_every=2",
)


def run_one(variant: str, seed: int, steps: int, overrides: tuple[str, ...]) -> dict[str, Any]:
    """Train one run; return its episodes (step, score, return) and greedy evaluation."""
    import torch

    from dqnlib import build_trainer
    from dqnlib.evaluation import evaluate
    from dqnlib.presets import resolve_config
    from dqnlib.training.callbacks import Callback
    from dqnlib.wrappers import make_minatar_env

    class Episodes(Callback):
        def __init__(self) -> None:
            self.rows: list[tuple[int, float, float]] = []

        def on_episode_end(self, trainer: Any, episode: Any) -> None:
            self.rows.append((episode.step, float(episode.score), float(episode.episode_return)))

    torch.set_num_threads(1)
    config = resolve_config(
        ENV_ID, VARIANTS[variant], seed=seed, steps=steps,
        overrides=("eval.every_steps=0", "early_stop.threshold=null", *overrides),
    )  # fmt: skip
    episodes = Episodes()
    trainer = build_trainer(config, callbacks=[episodes], progress=False)
    start = time.perf_counter()
    trainer.run()
    seconds = time.perf_counter() - start
    network = trainer.agent.q_network

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return network(torch.as_tensor(obs)).argmax(1).numpy()

    greedy = evaluate(policy, make_minatar_env(ENV_ID, thesis_reward=False), 10, seed=10_000)
    return {
        "variant": variant,
        "seed": seed,
        "episodes": episodes.rows,
        "greedy_mean": float(np.mean(greedy)),
        "seconds": seconds,
        "steps_per_second": steps / seconds,
    }


def curve(rows: list[tuple[int, float, float]], steps: int, window: int) -> list[float]:
    """Mean score of the episodes ending in each window (NaN for a window with none)."""
    ends = np.array([r[0] for r in rows]) if rows else np.zeros(0)
    scores = np.array([r[1] for r in rows]) if rows else np.zeros(0)
    out = []
    for lo in range(0, steps, window):
        mask = (ends > lo) & (ends <= lo + window)
        out.append(float(scores[mask].mean()) if mask.any() else float("nan"))
    return out


def write(results: list[dict[str, Any]], args: argparse.Namespace) -> Path:
    """CSV files and the plot; returns the plot's path."""
    prefix = RESULTS / (f"minatar_{args.tag}" if args.tag else "minatar")
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(f"{prefix}_episodes.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "seed", "step", "score", "thesis_return"])
        for r in results:
            w.writerows([r["variant"], r["seed"], *row] for row in r["episodes"])
    ends = list(range(args.window, args.steps + 1, args.window))
    curves: dict[str, np.ndarray] = {}
    with open(f"{prefix}_curve.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "seed", "step", "mean_score"])
        for variant in VARIANTS:
            per_seed = [
                curve(r["episodes"], args.steps, args.window)
                for r in results
                if r["variant"] == variant
            ]
            mine = [r for r in results if r["variant"] == variant]
            for r, values in zip(mine, per_seed, strict=True):
                w.writerows(
                    [variant, r["seed"], s, round(v, 3)] for s, v in zip(ends, values, strict=True)
                )
            curves[variant] = np.array(per_seed)
            mean = np.nanmean(curves[variant], axis=0)
            w.writerows([variant, "mean", s, round(v, 3)] for s, v in zip(ends, mean, strict=True))
    with open(f"{prefix}_summary.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "seeds", "steps", "final_window_mean", "final_window_min",
                    "final_window_max", "greedy_mean", "greedy_per_seed",
                    "steps_per_second"])  # fmt: skip
        for variant in VARIANTS:
            mine = [r for r in results if r["variant"] == variant]
            last = curves[variant][:, -1]
            w.writerow([
                variant, len(mine), args.steps, round(float(np.nanmean(last)), 2),
                round(float(np.nanmin(last)), 2), round(float(np.nanmax(last)), 2),
                round(float(np.mean([r["greedy_mean"] for r in mine])), 2),
                " ".join(f"{r['greedy_mean']:.1f}" for r in mine),
                round(float(np.mean([r["steps_per_second"] for r in mine])), 1),
            ])  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for variant, values in curves.items():
        ax.plot(ends, np.nanmean(values, axis=0), label=f"{variant} (mean of {len(values)})")
        ax.fill_between(ends, np.nanmin(values, axis=0), np.nanmax(values, axis=0), alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"mean game score per episode (window {args.window})")
    ax.set_title(f"{ENV_ID}: Dueling DDQN with and without the death partition", fontsize=10)
    ax.legend()
    fig.tight_layout()
    plot = Path(f"{prefix}_curve.png")
    fig.savefig(plot, dpi=120)
    return plot


def jobs_of(args: argparse.Namespace) -> list[tuple[str, int]]:
    """Every (variant, seed) pair of the study, seeds outermost."""
    return [(v, s) for s in range(args.seeds) for v in VARIANTS]


def save_run(runs: Path, result: dict[str, Any], steps: int, overrides: tuple[str, ...]) -> None:
    """Keep one finished run, with the settings it ran under."""
    path = runs / f"{result['variant']}_seed{result['seed']}.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"steps": steps, "overrides": list(overrides), **result}))
    tmp.replace(path)


def load_run(
    runs: Path, variant: str, seed: int, steps: int, overrides: tuple[str, ...]
) -> dict[str, Any] | None:
    """A kept run with exactly these settings, or None."""
    path = runs / f"{variant}_seed{seed}.json"
    if not path.exists():
        return None
    data = json.loads(path.read_text())
    if data.pop("steps") != steps or data.pop("overrides") != list(overrides):
        return None
    data["episodes"] = [tuple(row) for row in data["episodes"]]
    return data


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500_000, help="env steps per run")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. N-1 per variant")
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel (processes)")
    parser.add_argument("--window", type=int, default=None, help="curve window (steps/20)")
    parser.add_argument("--fast", action="store_true", help=f"add the overrides {FAST}")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override for both variants (repeatable)")  # fmt: skip
    parser.add_argument("--tag", default="", help="suffix of the result files")
    args = parser.parse_args(argv)
    args.window = args.window or max(args.steps // 20, 1)
    overrides = (*(FAST if args.fast else ()), *args.set)
    runs = RESULTS / (f"minatar_{args.tag}_runs" if args.tag else "minatar_runs")
    runs.mkdir(parents=True, exist_ok=True)
    kept = [load_run(runs, v, s, args.steps, overrides) for v, s in jobs_of(args)]
    todo = [job for job, r in zip(jobs_of(args), kept, strict=True) if r is None]
    results = [r for r in kept if r is not None]
    with ProcessPoolExecutor(max(1, min(args.jobs, len(todo) or 1))) as pool:
        futures = [pool.submit(run_one, v, s, args.steps, overrides) for v, s in todo]
        for future in as_completed(futures):
            result = future.result()
            save_run(runs, result, args.steps, overrides)
            results.append(result)
    results.sort(key=lambda r: (r["seed"], list(VARIANTS).index(r["variant"])))
    for r in results:
        print(f"{r['variant']:20s} seed {r['seed']}: greedy {r['greedy_mean']:.1f}, "
              f"{len(r['episodes'])} episodes, {r['steps_per_second']:.0f} steps/s")  # fmt: skip
    print(f"overrides: {list(overrides)}\nwrote {write(results, args)}")


if __name__ == "__main__":
    main()
