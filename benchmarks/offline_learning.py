"""Offline DQN from recorded datasets: every offline preset at its defaults, several seeds, and
each preset's Q estimate beside the return it gets (the overestimation plain DQN shows).

Each dataset's recipe (``RECIPES``): an env's default preset trained online for a number of env
steps (seed 0), then its saved network recorded with ``dqnlib dataset``'s ``record_policy``
for some episodes at some epsilon (seed 0):

- ``cartpole-weak``: CartPole-v1 after 3,000 env steps (a poor policy), 300 episodes at
  epsilon 0.6 (most actions random);
- ``cartpole-good``: CartPole-v1 after 20,000 env steps (the preset freezes its networks
  once an evaluation reaches 475, so its final network is that solved one), 50 episodes at
  epsilon 0.05;
- ``acrobot-weak`` / ``acrobot-good``: Acrobot-v1 after 20,000 env steps, its best evaluated
  network, 200 episodes at epsilon 0.6 / 100 episodes at epsilon 0.05.

Each preset then trains for 20,000 gradient steps, evaluated greedily every 1,000 steps on
10 episodes. After the run, its final network plays 10 more greedy episodes (seeds from
10,000): ``q_start`` is the mean over them of the network's value of its first state (the
largest output; none for ``bc``, whose outputs are logits) and ``return_start`` the mean
discounted return (the run's gamma) those episodes actually got from it.

    python -m benchmarks.offline_learning --dataset cartpole-weak --seeds 0 1 2

writes ``benchmarks/results/offline_<dataset>.csv`` (one row per preset and seed; runs already
there are kept, so the script resumes where it stopped) and ``offline_<dataset>.md``.
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).resolve().parent / "results"
PRESETS = ("dqn", "bc", "cql", "qr-cql", "bcq", "rem")
FIELDS = [
    "preset", "seed", "steps", "data_mean", "final", "last5", "best", "updates_per_s",
    "q_start", "return_start",
]  # fmt: skip


@dataclass(frozen=True)
class Recipe:
    """How a dataset is made: ``env_id``'s default preset trained for ``train_steps`` env
    steps (seed 0), its network (``best``: ``model_best.pt``) recorded for ``episodes``
    episodes at ``epsilon`` (seed 0) as ``dataset_id``."""

    dataset_id: str
    env_id: str
    train_steps: int
    best: bool
    episodes: int
    epsilon: float

    def describe(self) -> str:
        """The recipe in one sentence."""
        which = "its best evaluated network" if self.best else "its final network"
        return (
            f"the {self.env_id} preset after {self.train_steps:,} env steps, {which}, "
            f"{self.episodes} episodes at epsilon {self.epsilon}"
        )


RECIPES = {
    "cartpole-weak": Recipe("cartpole/weak-v0", "CartPole-v1", 3000, False, 300, 0.6),
    "cartpole-good": Recipe("cartpole/good-v0", "CartPole-v1", 20000, False, 50, 0.05),
    "acrobot-weak": Recipe("acrobot/weak-v0", "Acrobot-v1", 20000, True, 200, 0.6),
    "acrobot-good": Recipe("acrobot/good-v0", "Acrobot-v1", 20000, True, 100, 0.05),
}


def results_stem(name: str) -> str:
    """The results files' stem of dataset ``name`` (``offline_cartpole_weak``)."""
    return "offline_" + name.replace("-", "_")


def make_dataset(work: Path, recipe: Recipe) -> float:
    """Train the recipe's policy and record its dataset (under ``MINARI_DATASETS_PATH``);
    the dataset's mean return."""
    from dqnlib import build_trainer
    from dqnlib.offline.record import record_policy
    from dqnlib.presets import resolve_config

    config = resolve_config(recipe.env_id, None, seed=0, steps=recipe.train_steps)
    run_dir = work / f"policy-{recipe.dataset_id.replace('/', '-')}"
    build_trainer(config, run_dir, progress=False).run()
    recording = record_policy(
        run_dir,
        recipe.dataset_id,
        episodes=recipe.episodes,
        epsilon=recipe.epsilon,
        seed=0,
        best=recipe.best,
    )
    return recording.mean_return


def start_values(run_dir: Path, preset: str, episodes: int = 10) -> tuple[float, float]:
    """The final network's mean value of its first state over ``episodes`` greedy episodes
    (NaN for ``bc``) and the mean discounted return those episodes got from it."""
    import torch

    from dqnlib.envs.make import make_env
    from dqnlib.evaluation import greedy_policy
    from dqnlib.model_io import load_model
    from dqnlib.spaces import observation_layout

    network, config = load_model(run_dir / "model.pt")
    env = make_env(config.env_id, **config.env_kwargs)
    layout, policy, gamma = observation_layout(env.observation_space), greedy_policy(network), 0.0
    gamma = config.returns.gamma
    values, returns = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=10_000 + i)
        with torch.no_grad():
            values.append(float(network(torch.as_tensor(layout.encode_one(obs))).max()))
        total, scale, done = 0.0, 1.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(layout.encode_one(obs))[0])
            total, scale = total + scale * float(reward), scale * gamma
            done = terminated or truncated
        returns.append(total)
    env.close()
    q_start = float("nan") if preset == "bc" else float(np.mean(values))
    return q_start, float(np.mean(returns))


def run_one(recipe: Recipe, preset: str, seed: int, steps: int, work: Path) -> dict[str, float]:
    """One offline run at the preset's defaults; its evaluation summary."""
    from dqnlib import build_trainer
    from dqnlib.presets.offline import resolve_offline_config

    config = resolve_offline_config(
        recipe.dataset_id, recipe.env_id, preset, seed=seed, steps=steps
    )
    run_dir = work / f"{preset}-s{seed}"
    trainer = build_trainer(config, run_dir, progress=False)
    trainer.run()
    evals = pd.read_csv(run_dir / "eval.csv")
    evals = evals[evals.step % 1000 == 0]
    q_start, return_start = start_values(run_dir, preset)
    return {
        "final": float(evals.mean_return.iloc[-1]),
        "last5": float(evals.mean_return.iloc[-5:].mean()),
        "best": float(evals.mean_return.max()),
        "updates_per_s": steps / trainer.state.train_seconds,
        "q_start": q_start,
        "return_start": return_start,
    }


def _cell(values: pd.Series) -> str:
    return f"{values.mean():.1f} ({values.min():.1f}-{values.max():.1f})"


def _mean(values: pd.Series) -> str:
    values = values.dropna()
    return f"{values.mean():.1f} ({len(values)})" if len(values) else "-"


def write_table(name: str, rows: list[dict[str, str]]) -> None:
    """The markdown summary: mean and range over seeds per preset, and its ratio to the data's
    mean and to ``bc``'s (NaN without ``bc`` rows)."""
    recipe = RECIPES[name]
    frame = pd.DataFrame(rows).replace("", "nan").astype({k: float for k in FIELDS[2:]})
    seeds = " ".join(sorted({str(int(float(s))) for s in frame.seed}))
    data_mean = frame.data_mean.iloc[0]
    lines = [
        f"### Offline DQN on `{recipe.dataset_id}` ({name})",
        "",
        f"Dataset `{recipe.dataset_id}`: {recipe.describe()}, mean return {data_mean:.1f}. "
        f"Every preset at its defaults for {int(frame.steps.iloc[0]):,} gradient steps; greedy "
        "evaluation of 10 episodes every 1,000 steps; mean over seeds (min-max). Q at start: "
        "the final network's value of the first state, beside the discounted return it then "
        "got from there (10 greedy episodes; mean over the seeds that logged it, their number "
        f"in brackets). `python -m benchmarks.offline_learning --dataset {name} --seeds {seeds}`",
        "",
        "| preset | seeds | final | mean of the last 5 evaluations | best | x data mean "
        "(last 5) | x bc (last 5) | Q at start | discounted return from start | "
        "gradient steps/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    bc = frame[frame.preset == "bc"].last5.mean()
    for preset in PRESETS:
        part = frame[frame.preset == preset]
        if part.empty:
            continue
        final, last5, best = (_cell(part[c]) for c in ("final", "last5", "best"))
        q, g = _mean(part.q_start), _mean(part.return_start[part.q_start.notna()])
        if preset == "bc":
            g = _mean(part.return_start)
        lines.append(
            f"| {preset} | {len(part)} | {final} | {last5} | {best} | "
            f"{part.last5.mean() / data_mean:.2f} | {part.last5.mean() / bc:.3f} | {q} | {g} | "
            f"{part.updates_per_s.mean():.0f} |"
        )
    (RESULTS / f"{results_stem(name)}.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    """Make the dataset, run what the CSV lacks, write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", choices=sorted(RECIPES), default="cartpole-weak")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--presets", nargs="+", default=["dqn", "bc", "cql", "bcq", "rem"])
    args = parser.parse_args()
    recipe, path = RECIPES[args.dataset], RESULTS / f"{results_stem(args.dataset)}.csv"
    rows = list(csv.DictReader(path.open())) if path.is_file() else []
    done = {(r["preset"], int(r["seed"])) for r in rows}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        os.environ["MINARI_DATASETS_PATH"] = str(work / "datasets")
        data_mean = make_dataset(work, recipe)
        print(args.dataset, "data mean", round(data_mean, 2), flush=True)
        for seed in args.seeds:
            for preset in args.presets:
                if (preset, seed) in done:
                    continue
                started = time.perf_counter()
                result = run_one(recipe, preset, seed, args.steps, work)
                row = {"preset": preset, "seed": seed, "steps": args.steps}
                row.update(
                    data_mean=round(data_mean, 2), **{k: round(v, 2) for k, v in result.items()}
                )
                rows.append({k: str(row.get(k, "")) for k in FIELDS})
                with path.open("w", newline="") as f:
                    writer = csv.DictWriter(f, FIELDS)
                    writer.writeheader()
                    writer.writerows(rows)
                write_table(args.dataset, rows)
                print(preset, seed, result, f"{time.perf_counter() - started:.0f} s", flush=True)
    write_table(args.dataset, rows)


if __name__ == "__main__":
    main()
