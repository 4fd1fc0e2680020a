"""Learning curves on a task that needs memory: ``r2d2`` against a feed-forward ``dqn`` on
the same env, budget and small networks, several seeds.

``python -m benchmarks.recurrent_results`` (defaults: ``dqnlib/Recall-v0``, 700 env steps,
seeds 0 1 2) trains each preset on each seed one run at a time, reads each run's eval.csv
(greedy, ``--eval-episodes`` episodes every ``--eval-every`` env steps) and plays 100 greedy
episodes of the final agent; it writes ``results/recurrent_TAG.md``, ``_curves.csv``,
``_summary.csv`` and ``.png``. A memoryless policy scores 0 in expectation on the recall
tasks (+1 right, -1 wrong).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).parent / "results"
PRESETS = ("r2d2", "dqn")
SMALL = [
    "network.hidden_sizes=[32]", "network.recurrent_size=16", "train.learning_starts=200",
    "train.train_every=2", "train.batch_size=16", "exploration.eps_steps=400",
    "checkpoint.every_steps=0", "torch_threads=1",
]  # fmt: skip
"""tests/test_recurrent_learning.py's settings for the recall task."""


def train(env_id: str, preset: str, seed: int, steps: int, every: int, episodes: int,
          extra: Sequence[str] = ()) -> tuple[pd.DataFrame, float, float]:  # fmt: skip
    """One run: its eval curve, the final agent's mean of 100 greedy episodes, minutes."""
    import gymnasium as gym

    from dqnlib import build_trainer
    from dqnlib.evaluation import evaluate
    from dqnlib.presets import resolve_config

    evals = [f"eval.every_steps={every}", f"eval.episodes={episodes}"]
    settings = [*SMALL, *evals, "early_stop.threshold=null", *extra]
    config = resolve_config(env_id, preset, seed=seed, steps=steps, overrides=settings)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        trainer = build_trainer(config, Path(tmp) / "run", progress=False)
        trainer.run()
        minutes = (time.perf_counter() - start) / 60
        trainer.close()
        curve = pd.read_csv(Path(tmp) / "run" / "eval.csv")[["step", "mean_return"]]
    agent = trainer.agent
    final = evaluate(agent.predict, gym.make(env_id), 100, 7, agent.reset_predict)
    return curve, float(np.mean(final)), minutes


def write(tag: str, env_id: str, steps: int, curves: pd.DataFrame, summary: pd.DataFrame,
          command: str) -> list[Path]:  # fmt: skip
    """The result files of one study."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = RESULTS / f"recurrent_{tag}"
    curves.to_csv(f"{base}_curves.csv", index=False)
    summary.to_csv(f"{base}_summary.csv", index=False)
    grouped = summary.groupby("preset", sort=False)
    presets = pd.DataFrame({
        "seeds": grouped["seed"].count(), "mean_final": grouped["final"].mean(),
        "min_final": grouped["final"].min(), "max_final": grouped["final"].max(),
        "mean_minutes": grouped["minutes"].mean(),
    }).reset_index()  # fmt: skip
    presets.to_csv(f"{base}_presets.csv", index=False)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for preset, color in zip(PRESETS, ("tab:blue", "tab:orange"), strict=True):
        runs = curves[curves["preset"] == preset]
        for _, run in runs.groupby("seed"):
            ax.plot(run["step"], run["mean_return"], color=color, alpha=0.3, lw=1)
        mean = runs.groupby("step")["mean_return"].mean()
        ax.plot(mean.index, mean.values, color=color, lw=2, label=f"{preset} (mean of seeds)")
    ax.axhline(0.0, color="grey", lw=0.8, ls="--", label="chance")
    ax.set(xlabel="env steps", ylabel="greedy mean return", title=f"{env_id}, {steps} steps")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(f"{base}.png", dpi=100)
    plt.close(fig)
    lines = [
        f"# Recurrent results: {env_id}",
        "",
        f"`{command}`",
        "",
        "Each preset at its defaults but for the settings `SMALL` of "
        "benchmarks/recurrent_results.py (tests/test_recurrent_learning.py's, small networks) "
        f"and the command's --set ones, {steps} env steps; final = the mean of 100 greedy "
        "episodes of the final agent "
        "(a memoryless policy: 0 in expectation); minutes = wall time of training here (a "
        "loaded 2-core machine).",
        "",
        "| preset | seeds | mean final | min final | max final | mean minutes |",
        "|---|---|---|---|---|---|",
        *(
            f"| {r.preset} | {r.seeds} | {r.mean_final:.2f} | {r.min_final:.2f} | "
            f"{r.max_final:.2f} | {r.mean_minutes:.1f} |"
            for r in presets.itertuples()
        ),
        "",
        "| preset | seed | final | minutes |",
        "|---|---|---|---|",
        *(
            f"| {r.preset} | {r.seed} | {r.final:.2f} | {r.minutes:.1f} |"
            for r in summary.itertuples()
        ),
        "",
        f"Curves: `recurrent_{tag}.png` (each seed thin, the mean thick), "
        f"`recurrent_{tag}_curves.csv`.",
        "",
    ]
    Path(f"{base}.md").write_text("\n".join(lines))
    parts = (".md", "_curves.csv", "_summary.csv", "_presets.csv", ".png")
    return [Path(f"{base}{part}") for part in parts]


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line, run the study, write its files."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.recurrent_results")
    parser.add_argument("--env", default="dqnlib/Recall-v0")
    parser.add_argument("--steps", type=int, default=700)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eval-every", type=int, default=100)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--tag", default="recall")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.eval_every < 1 or args.eval_episodes < 1:
        parser.error("--steps, --eval-every and --eval-episodes must be >= 1")
    curves, rows = [], []
    for seed in args.seeds:
        for preset in PRESETS:
            curve, final, minutes = train(args.env, preset, seed, args.steps, args.eval_every,
                                          args.eval_episodes, args.set)  # fmt: skip
            curves.append(curve.assign(preset=preset, seed=seed))
            rows.append({"preset": preset, "seed": seed, "final": final, "minutes": minutes})
            print(f"{preset} seed {seed}: final {final:.2f} in {minutes:.1f} min", flush=True)
    command = "python -m benchmarks.recurrent_results " + " ".join(
        [
            f"--env {args.env}",
            f"--steps {args.steps}",
            "--seeds",
            *map(str, args.seeds),
            f"--eval-every {args.eval_every}",
            f"--eval-episodes {args.eval_episodes}",
            f"--tag {args.tag}",
            *(f"--set '{s}'" for s in args.set),
        ]
    )
    summary = pd.DataFrame(rows)
    for path in write(args.tag, args.env, args.steps, pd.concat(curves), summary, command):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
