"""The modern DQN family side by side (issue 17), run in resumable chunks.

    python -m benchmarks.family run --env CartPole-v1 [--algorithms dqn c51 ...] [--seeds 5]
                                    [--max-minutes 30]
    python -m benchmarks.family report

Every (env, algorithm, seed) run appends one row to results/family_raw.csv when it finishes;
``run`` skips the rows already there, so a chunk cut short (``--max-minutes``: no new run
starts after that, or a killed process) loses at most the run in progress. ``report``
writes results/family.md from the rows, with the curves' figures and family_summary.csv
(per env and algorithm, the figures the docs quote).

Protocol, per env:
- CartPole-v1: 20,000 env steps; a greedy evaluation of 10 episodes every 1,000 steps (its
  own env, reset seeds 1,000,000 + episode); solved at the first mean >= 475, after which
  the preset's early stop freezes learning (the thesis' rule) and the later evaluations give
  the stability (share still >= 475). Training seconds exclude evaluation.
- Acrobot-v1: 100,000 env steps; the greedy return of 10 episodes at the end (and every
  10,000 steps for the curve).
- MinAtar SpaceInvaders and Breakout: 100,000 env steps, epsilon over the first 10,000 (the
  presets' decay over 100,000 fits their 1M-step budget); evaluations every 25,000 steps,
  scored in the game's own reward (training sees the thesis' +1/-1 reward).
Each algorithm is the env's preset of that name (``dqnlib.presets``); DQN and Double DQN run
on the same network and schedule as the others (the ``-scaled`` settings on CartPole).
``sb3-contrib-qr-dqn`` is SB3-contrib's QR-DQN with the RL zoo's tuned hyperparameters for the
env and its budget (CartPole: 50,000 steps), under the same evaluation (it has no freeze
rule: a CartPole run stops at its first solve, so it has no stability figure); it runs where
``sb3_contrib`` imports (the bench extra, in the peers' venv: benchmarks/README.md).
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).parent / "results"
RAW = "family_raw.csv"
SUMMARY = "family_summary.csv"
EVAL_SEED = 1_000_000
SAME_NETWORK = {
    "CartPole-v1": ["network.hidden_sizes=[128,128]", "network.input_scale=bounds",
                    "network.dueling=true", "train.train_every=8", "train.gradient_steps=8"],
}  # fmt: skip
SHORT_BUDGET = ["exploration.eps_steps=10000"]  # the presets' 100k decay fits 1M steps
BUDGET = {"MinAtar/SpaceInvaders-v1": SHORT_BUDGET, "MinAtar/Breakout-v1": SHORT_BUDGET}
PROTOCOL = {
    "CartPole-v1": {"steps": 20_000, "eval_every": 1_000, "episodes": 10, "threshold": 475.0},
    "Acrobot-v1": {"steps": 100_000, "eval_every": 10_000, "episodes": 10, "threshold": None},
    "MinAtar/SpaceInvaders-v1": {"steps": 100_000, "eval_every": 25_000, "episodes": 10,
                                 "threshold": None},
    "MinAtar/Breakout-v1": {"steps": 100_000, "eval_every": 25_000, "episodes": 10,
                            "threshold": None},
}  # fmt: skip
PROTOCOL_TEXT = {
    "CartPole-v1": "20,000 env steps per seed; greedy evaluation of 10 episodes every 1,000 "
    "steps; learning freezes at the first mean >= 475 (stability: share of the later "
    "evaluations still >= 475). Training seconds exclude evaluation.",
    "Acrobot-v1": "100,000 env steps per seed; the greedy return of 10 episodes at the end.",
    "MinAtar/SpaceInvaders-v1": "100,000 env steps per seed (about 1 % of the budget of "
    "Obando-Ceron and Castro 2021), epsilon decaying over the first 10,000 (the presets' "
    "100,000 fit a 1M-step run); the greedy game score (the game's own reward) of 10 "
    "episodes at the end.",
    "MinAtar/Breakout-v1": "100,000 env steps per seed, epsilon decaying over the first "
    "10,000; the greedy game score of 10 episodes at the end.",
}
SB3_QRDQN = "sb3-contrib-qr-dqn"
ALGORITHMS = ("dqn", "ddqn", "c51", "qr-dqn", "iqn", "m-dqn", "m-iqn", "rainbow", "pqn", SB3_QRDQN)
ZOO_QRDQN = {  # rl-baselines3-zoo hyperparams/qrdqn.yml ("Tuned"); gradient_steps -1 = train_freq
    "CartPole-v1": {"n_timesteps": 50_000, "learning_rate": 2.3e-3, "batch_size": 64,
                    "buffer_size": 100_000,
                    "learning_starts": 1000, "gamma": 0.99, "target_update_interval": 10,
                    "train_freq": 256, "gradient_steps": 128, "exploration_fraction": 0.16,
                    "exploration_final_eps": 0.04, "net_arch": [256, 256], "n_quantiles": 10},
    "Acrobot-v1": {"n_timesteps": 100_000, "learning_rate": 6.3e-4, "batch_size": 128,
                   "buffer_size": 50_000,
                   "learning_starts": 0, "gamma": 0.99, "target_update_interval": 250,
                   "train_freq": 4, "gradient_steps": -1, "exploration_fraction": 0.12,
                   "exploration_final_eps": 0.1, "net_arch": [256, 256], "n_quantiles": 25},
}  # fmt: skip
FIELDS = (
    "env_id", "algorithm", "seed", "steps_to_solve", "seconds_to_solve", "stability",
    "final_return", "train_seconds", "wall_seconds", "updates", "env_steps", "curve",
)  # fmt: skip


def algorithm_config(env_id: str, algorithm: str, seed: int, steps: int) -> Any:
    """The preset ``algorithm`` of ``env_id`` with the shared network for DQN and Double."""
    from dqnlib.presets import resolve_config

    overrides = list(SAME_NETWORK.get(env_id, [])) if algorithm in ("dqn", "ddqn") else []
    overrides += BUDGET.get(env_id, [])
    overrides += ["eval.every_steps=0", "early_stop.threshold=null", "checkpoint.every_steps=0"]
    return resolve_config(env_id, algorithm, seed=seed, steps=steps, overrides=overrides)


def evaluation_env(env_id: str) -> Any:
    """The env the greedy evaluations play: a MinAtar id is registered first and scores the
    game's own reward (training sees the thesis' +1/-1 reward), the others are ``gym.make``'s."""
    import gymnasium as gym

    if env_id.startswith("MinAtar/"):
        from dqnlib.wrappers.minatar import make_minatar_env

        return make_minatar_env(env_id, thesis_reward=False)
    return gym.make(env_id)


class Curve:
    """The env's evaluation protocol for one run: when an evaluation is due, its greedy
    returns (``act``: observation batch -> actions), the time it took, and the run's metrics."""

    def __init__(self, env_id: str) -> None:
        self.protocol = PROTOCOL[env_id]
        self.threshold = self.protocol["threshold"]
        self.env = evaluation_env(env_id)
        self.points: list[tuple[int, float, float]] = []  # (env step, mean return, train s)
        self.next_step = self.protocol["eval_every"]
        self.eval_seconds = 0.0

    def due(self, step: int) -> bool:
        if step < self.next_step:
            return False
        while self.next_step <= step:
            self.next_step += self.protocol["eval_every"]
        return True

    def evaluate(self, step: int, act: Any, train_seconds: float) -> float:
        """Run the greedy evaluation now; its mean return (its time is not training time)."""
        from dqnlib.evaluation import evaluate

        start = time.perf_counter()
        mean = float(np.mean(evaluate(act, self.env, self.protocol["episodes"], EVAL_SEED)))
        self.eval_seconds += time.perf_counter() - start
        self.points.append((step, mean, train_seconds))
        return mean

    def solved(self, mean: float) -> bool:
        return self.threshold is not None and mean >= self.threshold

    def metrics(self) -> dict[str, Any]:
        points = self.points
        first = next((i for i, (_, m, _) in enumerate(points) if self.solved(m)), None)
        later = points[first + 1 :] if first is not None else []
        return {
            "steps_to_solve": points[first][0] if first is not None else "",
            "seconds_to_solve": round(points[first][2], 2) if first is not None else "",
            "stability": _share(later, self.threshold),
            "final_return": points[-1][1] if points else "",
            "curve": json.dumps([[step, round(mean, 2)] for step, mean, _ in points]),
        }


def run_one(env_id: str, algorithm: str, seed: int) -> dict[str, Any]:
    """Train one seed of one algorithm under the env's protocol; the result row."""
    if algorithm == SB3_QRDQN:
        return run_sb3_qrdqn(env_id, seed)
    from dqnlib import build_trainer
    from dqnlib.training.callbacks import Callback

    config = algorithm_config(env_id, algorithm, seed, PROTOCOL[env_id]["steps"])
    curve = Curve(env_id)

    class Evaluate(Callback):
        def on_step(self, trainer) -> None:
            state = trainer.state
            if not curve.due(state.step):
                return
            before = curve.eval_seconds
            mean = curve.evaluate(state.step, trainer.agent.predict, state.train_seconds)
            state.eval_seconds += curve.eval_seconds - before
            if curve.solved(mean):
                state.learning = False  # the thesis' freeze once solved

    wall = time.perf_counter()
    trainer = build_trainer(config, callbacks=[Evaluate()], progress=False)
    trainer.run()
    return {
        "env_id": env_id,
        "algorithm": algorithm,
        "seed": seed,
        **curve.metrics(),
        "train_seconds": round(trainer.state.train_seconds, 2),
        "wall_seconds": round(time.perf_counter() - wall, 2),
        "updates": trainer.agent.num_updates,
        "env_steps": trainer.state.step,
    }


def run_sb3_qrdqn(env_id: str, seed: int) -> dict[str, Any]:
    """SB3-contrib's QR-DQN with the RL zoo's hyperparameters for ``env_id`` under the same
    protocol; it has no freeze rule, so a CartPole run stops at its first solve."""
    from sb3_contrib import QRDQN
    from stable_baselines3.common.callbacks import BaseCallback

    curve = Curve(env_id)
    start = time.perf_counter()

    def train_seconds() -> float:
        return time.perf_counter() - start - curve.eval_seconds

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if not curve.due(self.num_timesteps):
                return True
            act = lambda obs: self.model.predict(obs, deterministic=True)[0]  # noqa: E731
            return not curve.solved(curve.evaluate(self.num_timesteps, act, train_seconds()))

    hyper = dict(ZOO_QRDQN[env_id])
    steps = hyper.pop("n_timesteps")  # the zoo's budget (CartPole: 50k, beyond our 20k)
    net = {"net_arch": hyper.pop("net_arch"), "n_quantiles": hyper.pop("n_quantiles")}
    model = QRDQN("MlpPolicy", env_id, seed=seed, policy_kwargs=net, device="cpu", **hyper)
    model.learn(steps, callback=Evaluate())
    return {
        "env_id": env_id,
        "algorithm": SB3_QRDQN,
        "seed": seed,
        **curve.metrics(),
        "train_seconds": round(train_seconds(), 2),
        "wall_seconds": round(time.perf_counter() - start, 2),
        "updates": int(model._n_updates),
        "env_steps": int(model.num_timesteps),
    }


def _share(later: list[tuple[int, float, float]], threshold: float | None) -> float | str:
    """The share of ``later`` evaluations at or above ``threshold`` ("" when none)."""
    if not later or threshold is None:
        return ""
    return round(sum(mean >= threshold for _, mean, _ in later) / len(later), 3)


def done_runs(path: Path) -> set[tuple[str, str, int]]:
    """(env, algorithm, seed) of the rows already written."""
    if not path.exists():
        return set()
    with path.open(newline="") as handle:
        return {(r["env_id"], r["algorithm"], int(r["seed"])) for r in csv.DictReader(handle)}


def append_row(path: Path, row: dict[str, Any]) -> None:
    """Append one finished run (the header first in a new file), flushed to disk."""
    new = not path.exists()
    with path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, FIELDS)
        if new:
            writer.writeheader()
        writer.writerow(row)


def run(env_id: str, algorithms: Sequence[str], seeds: int, max_minutes: float, out: Path) -> int:
    """Run what is missing, seed by seed across algorithms; stop starting runs after
    ``max_minutes``. Returns how many runs are still missing."""
    import torch

    torch.set_num_threads(1)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RAW
    deadline = time.monotonic() + 60 * max_minutes
    todo = [(a, s) for s in range(seeds) for a in algorithms
            if (env_id, a, s) not in done_runs(path)]  # fmt: skip
    for index, (algorithm, seed) in enumerate(todo):
        if time.monotonic() > deadline:
            print(f"time is up: {len(todo) - index} runs left for the next chunk")
            return len(todo) - index
        row = run_one(env_id, algorithm, seed)
        append_row(path, row)
        print(json.dumps({k: v for k, v in row.items() if k != "curve"}), flush=True)
    return 0


def _mean(values: Any) -> str:
    return f"{values.mean():.2f}" if len(values) else "-"


def _median(values: list[float]) -> str:
    return f"{np.median(values):,.0f}" if values else "-"


def report(out: Path) -> Path:
    """results/family.md: per env and algorithm, medians and spreads over the seeds run."""
    import pandas as pd

    frame = pd.read_csv(out / RAW)
    lines = ["# The modern DQN family (benchmarks/family.py)", "",
             "Rows: one per seed run; `python -m benchmarks.family report` rewrites this page.",
             ""]  # fmt: skip
    for env_id, rows in frame.groupby("env_id", sort=False):
        section = _slug(env_id)  # a snippet name: docs/family/
        lines += [
            f"## {env_id}",
            "",
            PROTOCOL_TEXT[env_id],
            "",
            f"<!-- --8<-- [start:{section}] -->",
        ]
        solve = PROTOCOL[env_id]["threshold"] is not None
        if solve:
            lines += [
                "| algorithm | seeds | solved | median steps to 475 (min-max) | median train s to "
                "solve | env steps/s while learning | stability after solving |",
                "|---|---|---|---|---|---|---|",
            ]
        else:
            lines += [
                "| algorithm | seeds | mean final return (std) | min-max | median train s | "
                "env steps/s |",
                "|---|---|---|---|---|---|",
            ]
        for algorithm in ALGORITHMS:
            runs = rows[rows.algorithm == algorithm]
            if runs.empty:
                continue
            if solve:
                solved = runs.steps_to_solve.dropna()
                spread = f"{solved.min():,.0f}-{solved.max():,.0f}" if len(solved) else "-"
                lines.append(
                    f"| {algorithm} | {len(runs)} | {len(solved)}/{len(runs)} | "
                    f"{_median(list(solved))} ({spread}) | "
                    f"{_median(list(runs.seconds_to_solve.dropna()))} | "
                    f"{_median(list((runs.steps_to_solve / runs.seconds_to_solve).dropna()))} | "
                    f"{_mean(runs.stability.dropna())} |"
                )
            else:
                final = runs.final_return
                std = f"{final.std():.1f}" if len(final) > 1 else "one seed"
                lines.append(
                    f"| {algorithm} | {len(runs)} | {final.mean():.1f} ({std}) | "
                    f"{final.min():.1f} to {final.max():.1f} | "
                    f"{_median(list(runs.train_seconds))} | "
                    f"{_median(list(runs.env_steps / runs.train_seconds))} |"
                )
        lines += [f"<!-- --8<-- [end:{section}] -->", ""]
    page = out / "family.md"
    page.write_text("\n".join(lines))
    summary(frame).to_csv(out / SUMMARY, index=False)
    for env_id, rows in frame.groupby("env_id", sort=False):
        plot_curves(env_id, rows, out / f"family_{_slug(env_id)}_curves.png")
    return page


def summary(frame: Any) -> Any:
    """Per env (its slug) and algorithm: seeds, final return mean/std/min/max, median train
    seconds and updates, the figures the docs quote (results/family_summary.csv)."""
    grouped = frame.assign(env=frame.env_id.map(_slug)).groupby(["env", "algorithm"], sort=False)
    table = grouped.agg(
        seeds=("seed", "size"),
        final_mean=("final_return", "mean"),
        final_std=("final_return", "std"),
        final_min=("final_return", "min"),
        final_max=("final_return", "max"),
        median_train_seconds=("train_seconds", "median"),
        median_updates=("updates", "median"),
    )
    return table.reset_index().round(3)


def _slug(env_id: str) -> str:
    return env_id.split("-")[0].replace("/", "_").lower()


def plot_curves(env_id: str, rows: Any, path: Path) -> Path:
    """The greedy evaluation return against env steps, a panel per algorithm: each seed's
    curve, and their mean over the steps every seed reached (the rows' ``curve`` column)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    present = [a for a in ALGORITHMS if not rows[rows.algorithm == a].empty]
    columns = 2 if len(present) == 4 else min(3, len(present))  # readable at a page's width
    lines = -(-len(present) // columns)
    fig, axes = plt.subplots(lines, columns, figsize=(2.6 * columns, 2.3 * lines + 0.6),
                             sharex=True, sharey=True, squeeze=False)  # fmt: skip
    for ax, algorithm in zip(axes.flat, present, strict=False):
        runs = rows[rows.algorithm == algorithm]
        curves = [dict(json.loads(c)) for c in runs.curve if isinstance(c, str) and c != "[]"]
        for curve in curves:
            ax.plot(list(curve), list(curve.values()), color="grey", lw=0.8, alpha=0.6)
        common = sorted(set.intersection(*(set(c) for c in curves))) if curves else []
        if common:
            ax.plot(common, [np.mean([c[s] for c in curves]) for s in common], color="C0", lw=2)
        ax.set_title(f"{algorithm} ({len(curves)} seeds)", fontsize=9)
    for ax in axes.flat[len(present) :]:
        ax.set_visible(False)
    for ax in axes.flat:  # 20k, not 20000: labels that fit under a narrow panel
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
    for ax in axes[-1]:
        ax.set_xlabel("env step")
    for ax in axes[:, 0]:
        ax.set_ylabel("greedy return")
    fig.suptitle(f"{env_id}: each seed (grey) and the mean (blue)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.family",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", required=True)
    go = commands.add_parser("run", help="run the missing (env, algorithm, seed) rows")
    go.add_argument("--env", choices=sorted(PROTOCOL), default="CartPole-v1")
    go.add_argument(
        "--algorithms",
        nargs="+",
        choices=ALGORITHMS,
        default=[a for a in ALGORITHMS if a != SB3_QRDQN],
        help=f"default: every dqnlib preset ({SB3_QRDQN} runs only when named)",
    )
    go.add_argument("--seeds", type=int, default=5, help="seeds 0 .. N-1 (default 5)")
    go.add_argument(
        "--max-minutes",
        type=float,
        default=float("inf"),
        help="start no new run after this many minutes (a resumable chunk)",
    )
    go.add_argument("--out", type=Path, default=RESULTS)
    show = commands.add_parser("report", help="write results/family.md from the rows")
    show.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    if args.command == "run":
        if SB3_QRDQN in args.algorithms and importlib.util.find_spec("sb3_contrib") is None:
            parser.error(f"{SB3_QRDQN} needs sb3-contrib (the bench extra, in the peers' venv)")
        run(args.env, args.algorithms, args.seeds, args.max_minutes, args.out)
        return 0
    print(report(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
