"""MinAtar by the clock: each game's preset against the published DQN scores at 5M frames.

    python -m benchmarks.minatar_clock [--games GAME ...] [--seeds 3] [--episodes 100]
                                       [--work DIR] [--raw CSV]

Each run is ``python -m dqnlib train MinAtar/GAME-v1 --preset P --seed S --steps BUDGET
--no-progress`` in a fresh process, with the preset's own env-step budget passed explicitly
(so the result holds for ``--steps`` too), timed from its spawn to its exit: the import,
the set-up, the periodic evaluations and the checkpoints all count. Its final networks
(``model.pt``, not the best evaluation's) then play ``--episodes`` greedy episodes on the
game's own score (``thesis_reward=False``), 20 envs at a time, seeds 10,000 (S + 1) on.
One run at a time: time it with nothing else on the machine. Each finished run is appended
to the raw CSV at once with its training curve (episode scores in windows, by env steps
and wall seconds) beside it; a run already there is skipped, so an interrupted study goes on
where it stopped. The page (``results/minatar_clock.md``) and its figure are rewritten after
every run (``benchmarks.minatar_clock_report``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
RAW = RESULTS / "minatar_clock_raw.csv"
CURVES = RESULTS / "minatar_clock_curves.csv"
GAMES = ("Asterix", "Breakout", "Freeway", "Seaquest", "SpaceInvaders")
PRESETS = {game: ("pqn",) for game in GAMES}
"""The presets timed per game: each game's preset file's ``pqn`` (its own budget)."""
EVAL_ENVS = 20
"""Envs the final evaluation plays at once (``evaluate_batched``: env i plays episodes i,
i + 20, ...; its first reset seed 10,000 (S + 1) + i)."""
WINDOWS = 40
"""Points of a run's training curve: the mean score of the episodes ending in each window."""
FIELDS = (
    "game",
    "preset",
    "seed",
    "env_steps",
    "seconds",
    "train_seconds",
    "score",
    "score_std",
    "episodes",
    "eval_seconds",
    "load",
    "returncode",
)
CURVE_FIELDS = ("game", "preset", "seed", "step", "wall_seconds", "score")


def budget(env_id: str, preset: str) -> int:
    """The env-step budget ``preset`` states for ``env_id`` (``train.total_steps``)."""
    from dqnlib.presets import resolve_config

    return resolve_config(env_id, preset).train.total_steps


def train(env_id: str, preset: str, seed: int, steps: int, run_dir: Path) -> tuple[float, int]:
    """Run ``dqnlib train`` in a fresh process; its wall seconds from spawn and exit code."""
    command = [
        sys.executable, "-m", "dqnlib", "train", env_id, "--preset", preset,
        "--seed", str(seed), "--steps", str(steps), "--no-progress", "--run-dir", str(run_dir),
    ]  # fmt: skip
    start = time.perf_counter()
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        sys.stderr.write(done.stdout[-2000:] + done.stderr[-2000:])
    return seconds, done.returncode


def final_scores(run_dir: Path, episodes: int, seed: int) -> list[float]:
    """Game scores of ``episodes`` greedy episodes of the run's final networks."""
    from dqnlib.builders import make_env
    from dqnlib.evaluation import evaluate_batched, greedy_policy
    from dqnlib.model_io import load_model

    network, config = load_model(run_dir / "model.pt")
    kwargs = {**config.env_kwargs, "thesis_reward": False}
    envs = [make_env(config.env_id, **kwargs) for _ in range(min(EVAL_ENVS, episodes))]
    return evaluate_batched(greedy_policy(network), envs, episodes, seed=10_000 * (seed + 1))


def curve(run_dir: Path, steps: int) -> pd.DataFrame:
    """The run's training episodes' game scores, averaged in ``WINDOWS`` windows of env
    steps: the window's end step, the wall seconds of its last episode and the mean score (a
    run trained on the game's own reward logs it as the return, with no score column)."""
    episodes = pd.read_csv(run_dir / "episodes.csv")
    if "score" not in episodes:
        episodes["score"] = episodes["episode_return"]
    edges = np.linspace(0, steps, WINDOWS + 1)
    window = np.clip(np.searchsorted(edges, episodes["step"], side="left") - 1, 0, WINDOWS - 1)
    grouped = episodes.groupby(window)
    return pd.DataFrame(
        {
            "step": edges[1:][grouped.size().index],
            "wall_seconds": grouped["wall_time"].max().to_numpy(),
            "score": grouped["score"].mean().to_numpy(),
        }
    )


def done_runs(raw: Path) -> set[tuple[str, str, int]]:
    """(game, preset, seed) of the runs the raw CSV holds."""
    if not raw.exists():
        return set()
    rows = pd.read_csv(raw)
    return {
        (g, p, int(s)) for g, p, s in zip(rows["game"], rows["preset"], rows["seed"], strict=True)
    }


def run_one(
    game: str, preset: str, seed: int, episodes: int, work: Path
) -> tuple[dict, pd.DataFrame]:
    """Train and score one (game, preset, seed); its raw row and its curve."""
    env_id = f"MinAtar/{game}-v1"
    steps = budget(env_id, preset)
    run_dir = work / f"{game}_{preset}_s{seed}"
    shutil.rmtree(run_dir, ignore_errors=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    seconds, code = train(env_id, preset, seed, steps, run_dir)
    row = {"game": game, "preset": preset, "seed": seed, "env_steps": steps,
           "seconds": round(seconds, 1), "load": round(load, 2), "returncode": code}  # fmt: skip
    if code != 0:
        return row | {"score": float("nan"), "episodes": 0}, pd.DataFrame()
    evals = pd.read_csv(run_dir / "eval.csv")
    start = time.perf_counter()
    scores = final_scores(run_dir, episodes, seed)
    row |= {
        "train_seconds": round(float(evals["train_seconds"].iloc[-1]), 1),
        "score": round(float(np.mean(scores)), 2),
        "score_std": round(float(np.std(scores)), 2),
        "episodes": episodes,
        "eval_seconds": round(time.perf_counter() - start, 1),
    }
    points = curve(run_dir, steps).assign(game=game, preset=preset, seed=seed)
    return row, points


def append(path: Path, frame: pd.DataFrame, columns: tuple[str, ...] | list[str]) -> None:
    """Add rows to a CSV (its header first if new)."""
    frame.reindex(columns=list(columns)).to_csv(
        path, mode="a", header=not path.exists(), index=False
    )


def main(argv: list[str] | None = None) -> int:
    """Run the missing (game, preset, seed) runs one at a time, rewriting the page after each."""
    from benchmarks.minatar_clock_report import write_page

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", nargs="+", default=list(GAMES), choices=GAMES)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--work", type=Path, default=None, help="run dirs (default: a temp dir)")
    parser.add_argument("--raw", type=Path, default=RAW)
    parser.add_argument("--curves", type=Path, default=CURVES)
    parser.add_argument("--out", type=Path, default=RESULTS / "minatar_clock.md")
    args = parser.parse_args(argv)
    work = args.work or Path(tempfile.mkdtemp(prefix="minatar_clock_"))
    have = done_runs(args.raw)
    for seed in range(args.seeds):
        for game in args.games:
            for preset in PRESETS[game]:
                if (game, preset, seed) in have:
                    continue
                row, points = run_one(game, preset, seed, args.episodes, work)
                append(args.raw, pd.DataFrame([row]), FIELDS)
                if len(points):
                    append(args.curves, points, CURVE_FIELDS)
                print(f"{game} {preset} seed {seed}: {row['score']} in {row['seconds']} s")
                write_page(args.raw, args.curves, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
