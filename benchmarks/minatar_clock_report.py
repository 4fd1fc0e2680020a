"""The MinAtar-by-the-clock page and figure, from the raw runs of ``benchmarks.minatar_clock``.

python -m benchmarks.minatar_clock_report   # rewrite them from the committed CSVs
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).resolve().parent / "results"
ANCHORS = {"Asterix": 17.0, "Breakout": 10.0, "Freeway": 50.0, "Seaquest": 20.0,
           "SpaceInvaders": 43.0}  # fmt: skip
"""DQN's score after 5M frames, read off the training-return figure of the MinAtar README
(Young & Tian 2019, 30 seeds): the anchors every game's preset must reach."""
MINUTES = 5.0
"""The wall time, spawn to exit, within which a preset must reach its game's anchor."""
TWICE = {"Breakout": 15.0, "SpaceInvaders": 15.0}
"""Games whose preset must reach twice the anchor, and the minutes it may take."""


def verdict(game: str, scores: pd.Series, minutes: pd.Series) -> tuple[str, str]:
    """Whether the runs reach the anchor within ``MINUTES`` (the mean score over seeds, the
    slowest run's minutes) and, for the ``TWICE`` games, twice it within their minutes."""
    mean, slowest = scores.mean(), minutes.max()
    anchor = "yes" if mean >= ANCHORS[game] and slowest <= MINUTES else "no"
    if game not in TWICE:
        return anchor, "-"
    twice = mean >= 2 * ANCHORS[game] and slowest <= TWICE[game]
    return anchor, "yes" if twice else "no"


def table(raw: pd.DataFrame) -> list[str]:
    """One row per (game, preset): budget, minutes, each seed's final score and the verdicts."""
    lines = [
        "| env | preset | env steps | seeds | minutes, spawn to exit (mean; slowest) | final "
        "greedy score per seed | mean | DQN @ 5M frames | x anchor | anchor within "
        f"{MINUTES:g} min | 2x anchor within 15 min |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (game, preset), runs in raw.groupby(["game", "preset"], sort=False):
        runs = runs.sort_values("seed")
        ok = runs[runs["returncode"] == 0]
        minutes = runs["seconds"] / 60
        scores = ", ".join(f"{s:.1f}" for s in ok["score"]) or "-"
        mean = ok["score"].mean() if len(ok) else float("nan")
        anchor, twice = verdict(game, ok["score"], minutes) if len(ok) == len(runs) else (
            "no (a run failed)", "-")  # fmt: skip
        lines.append(
            f"| MinAtar/{game}-v1 | `{preset}` | {int(runs['env_steps'].iloc[0]):,} | "
            f"{len(runs)} | {minutes.mean():.1f}; {minutes.max():.1f} | {scores} | {mean:.1f} | "
            f"{ANCHORS[game]:g} | {mean / ANCHORS[game]:.2f} | {anchor} | {twice} |"
        )
    return lines


def figure(curves: pd.DataFrame, raw: pd.DataFrame, path: Path) -> bool:
    """Training score by wall seconds (top) and by env steps (bottom), each seed a line, the
    anchor dashed, the final greedy scores as dots; False without matplotlib or curves."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    games = [g for g in ANCHORS if g in set(curves["game"])]
    if not games:
        return False
    fig, axes = plt.subplots(2, len(games), figsize=(3.2 * len(games), 5.6), squeeze=False)
    for column, game in enumerate(games):
        runs = curves[curves["game"] == game]
        for (preset, seed), run in runs.groupby(["preset", "seed"]):
            final = raw[(raw["game"] == game) & (raw["preset"] == preset) & (raw["seed"] == seed)]
            for row, x in enumerate(("wall_seconds", "step")):
                axis = axes[row][column]
                (line,) = axis.plot(run[x], run["score"], linewidth=1.0, alpha=0.8)
                end = final["seconds"] if x == "wall_seconds" else final["env_steps"]
                axis.plot(end, final["score"], "o", color=line.get_color(), markersize=4)
        for row, label in enumerate(("wall seconds (dots: spawn to exit)", "env steps")):
            axis = axes[row][column]
            axis.axhline(ANCHORS[game], color="grey", linestyle="--", linewidth=1.0)
            if row == 0:
                axis.axvline(60 * MINUTES, color="grey", linestyle=":", linewidth=1.0)
                axis.set_title(f"MinAtar/{game}-v1", fontsize=10)
            axis.set_xlabel(label, fontsize=9)
            axis.tick_params(labelsize=9)
        axes[0][column].set_ylabel("score (training episodes)" if column == 0 else "", fontsize=9)
    fig.suptitle(
        "Lines: training episodes' game score per window, one per seed; dots: final greedy "
        "score (100 episodes); dashed: DQN at 5M frames; dotted: 5 minutes",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def write_page(raw_path: Path, curves_path: Path, out: Path) -> None:
    """Rewrite ``out`` (the table) and its figure from the raw runs and curves."""
    raw = pd.read_csv(raw_path)
    curves = pd.read_csv(curves_path) if curves_path.exists() else pd.DataFrame()
    png = out.with_name(out.stem + "_curves.png")
    drawn = len(curves) and figure(curves, raw, png)
    load = raw["load"].to_numpy(dtype=float)
    lines = [
        "# MinAtar by the clock: every game's preset against DQN at 5M frames",
        "",
        "Each run is `dqnlib train MinAtar/GAME-v1 --preset P --seed S --steps BUDGET` in a "
        "fresh process, the preset's own budget passed explicitly, timed from its spawn to "
        "its exit (import, set-up, periodic evaluations and checkpoints counted), one run at a "
        "time on this machine's 2 cores; then its final networks (`model.pt`) play 100 "
        "greedy episodes on the game's own score (20 envs at a time, seeds 10,000 (S + 1) "
        "on). Anchors: DQN after 5M "
        "frames, read off the MinAtar README's training-return figure (Young & Tian 2019, 30 "
        "seeds); a preset passes when the mean of its seeds' final scores is at least the "
        f"anchor and its slowest run took at most {MINUTES:g} minutes (Breakout and "
        "SpaceInvaders: twice the anchor within 15 minutes too). 1-minute load average at "
        f"each run's start: {np.nanmin(load):.2f}-{np.nanmax(load):.2f}.",
        "",
        "Command: `python -m benchmarks.minatar_clock` (resumable: it skips the runs in "
        "`minatar_clock_raw.csv`); the page alone: `python -m benchmarks.minatar_clock_report`.",
        "",
        "<!-- --8<-- [start:table] -->",
        *table(raw),
        "<!-- --8<-- [end:table] -->",
        "",
    ]
    if drawn:
        lines += [f"![MinAtar by the clock]({png.name})", ""]
    out.write_text("\n".join(lines))


if __name__ == "__main__":
    write_page(
        RESULTS / "minatar_clock_raw.csv",
        RESULTS / "minatar_clock_curves.csv",
        RESULTS / "minatar_clock.md",
    )
