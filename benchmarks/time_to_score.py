"""Time to score against the peers: wall seconds from a run's spawn to a confirmed greedy hit.

    python -m benchmarks.time_to_score [--envs ENV ...] [--seeds 5] [--limit 600]
                                       [--ours ENV=PRESET ...] [--only CONTENDER ...]
                                       [--python PY] [--raw CSV] [--out MD]

Every run is a fresh process (`benchmarks.time_to_score_run`) timed from its spawn: the
library's import and set-up, its training and the protocol's evaluations all count
(`benchmarks.score_protocol`: 10 greedy episodes every fixed interval of env steps, a hit
confirmed by 100 more). A run with no hit by ``--limit`` seconds is censored (killed); one
whose own budget ends first is censored too, and says so. Round r plays seed r of every env
and contender, the contenders' order rotated each round (drift falls on all alike); one run
at a time. Each finished run is appended to the raw CSV at once, and a run already there is
not run again: interrupt and rerun to go on (resumable chunks). The table (medians with
censored runs counted as never, and ours against the best peer's median) is rewritten after
every run. Peers need their venv (benchmarks/README.md): pass its interpreter with
``--python``; dqnlib runs in it too (it sees the system's packages), so all share one Python.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import selectors
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from statistics import median

import pandas as pd

from benchmarks.score_protocol import CONFIRM, EPISODES, TASKS

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
OURS = {
    "CartPole-v1": "dueling-ddqn-scaled",
    "Acrobot-v1": "m-dqn",
    "LunarLander-v3": "tuned",
    "MountainCar-v0": "dqn",
}
"""The preset each env is judged on (``--ours`` replaces one): CartPole's chosen on held-out
seeds (`benchmarks.cartpole_solve.BEST_PRESET`), Acrobot's the fastest per second of the
family table's (results/family.md), LunarLander's and MountainCar's their preset files'."""
PEERS = ("sb3-dqn", "sb3-qrdqn", "tianshou-dqn")
FIELDS = (
    "env",
    "contender",
    "seed",
    "outcome",
    "seconds",
    "env_steps",
    "evals",
    "best_mean",
    "note",
    "load",
    "threads",
)


def contenders(env_id: str, ours: dict[str, str]) -> list[str]:
    """``dqnlib:PRESET`` for the env, then the peers that have settings for it."""
    from benchmarks.peer_settings import TIANSHOU_DQN

    peers = [p for p in PEERS if p != "tianshou-dqn" or env_id in TIANSHOU_DQN]
    return [f"dqnlib:{ours[env_id]}", *peers]


def run_once(
    python: str, contender: str, env_id: str, seed: int, limit: float, threads: int = 1
) -> dict:
    """Spawn one run and time it to its hit, its end, its failure or the limit; ``threads``
    caps every library's intra-op threads alike (dqnlib's default is 1; torch's is the core
    count, whose spinning threads cost more than they give to these small networks)."""
    command = [python, "-m", "benchmarks.time_to_score_run", contender, env_id, str(seed)]
    caps = {name: str(threads) for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env = os.environ | caps | {"PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    start = time.perf_counter()
    child = subprocess.Popen(
        command,
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    row = {
        "env": env_id,
        "contender": contender,
        "seed": seed,
        "outcome": "censored",
        "seconds": math.inf,
        "env_steps": "",
        "evals": 0,
        "best_mean": "",
        "note": f"no hit in {limit:g} s",
        "load": round(load, 2),
        "threads": threads,
    }
    best = -math.inf
    stderr: list[str] = []
    with selectors.DefaultSelector() as selector:
        selector.register(child.stdout, selectors.EVENT_READ, "out")
        selector.register(child.stderr, selectors.EVENT_READ, "err")
        open_streams = 2
        while open_streams:
            left = limit - (time.perf_counter() - start)
            if left <= 0:
                break
            for key, _ in selector.select(timeout=min(left, 1.0)):
                line = key.fileobj.readline()
                if not line:
                    selector.unregister(key.fileobj)
                    open_streams -= 1
                    continue
                if key.data == "err":
                    stderr = [*stderr[-20:], line.rstrip()]
                    continue
                try:
                    event = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if event.get("event") == "eval":
                    row["evals"] += 1
                    best = max(best, event["mean"])
                    row["env_steps"] = event["step"]
                    if event.get("hit"):
                        row |= {
                            "outcome": "hit",
                            "seconds": time.perf_counter() - start,
                            "note": f"confirmed at {event['confirm']:.1f}",
                        }
                        open_streams = 0
                        break
                elif event.get("event") == "end":
                    row |= {
                        "env_steps": event["step"],
                        "note": f"its budget ended at {event['step']} env steps, no hit",
                    }
    _stop(child)
    if row["outcome"] != "hit" and child.returncode not in (0, None, -signal.SIGKILL):
        last = next((line for line in reversed(stderr) if line.strip()), "no message")
        row |= {"outcome": "error", "note": f"exit {child.returncode}: {last[:200]}"}
    row["best_mean"] = "" if best == -math.inf else round(best, 2)
    return row


def _stop(child: subprocess.Popen) -> None:
    if child.poll() is None:
        os.killpg(child.pid, signal.SIGKILL)
    child.wait()


def read_raw(path: Path) -> list[dict]:
    """The runs recorded so far (seconds as floats, inf for censored ones)."""
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        row["seconds"], row["seed"] = float(row["seconds"]), int(row["seed"])
    return rows


def append_raw(path: Path, row: dict) -> None:
    """Add one run to the raw CSV (its header first if new)."""
    pd.DataFrame([row], columns=FIELDS).to_csv(
        path, mode="a", header=not path.exists(), index=False
    )


def _seconds(value: float) -> str:
    return "never" if math.isinf(value) else f"{value:.1f}"


def table(rows: list[dict], limit: float) -> str:
    """The results page: per env, each contender's runs, and ours against the best peer."""
    lines = [
        "# Time to score against the peers (wall clock, start-up and evaluation counted)",
        "",
        f"Protocol: `benchmarks/score_protocol.py` ({EPISODES} greedy episodes at a fixed "
        f"interval of env steps, a hit confirmed by {CONFIRM} more); each run a fresh process "
        "timed from its spawn, every library at the same torch thread count "
        f"({', '.join(sorted({str(r['threads']) for r in rows}))}); censored at {limit:g} s "
        "or at the end of the contender's own budget (counted as never: a median is 'never' "
        "when half the runs or more are). "
        "Settings and their sources: `benchmarks/peer_settings.py`. Command: `python -m "
        "benchmarks.time_to_score --python /work/venv-bench/bin/python`.",
        "",
    ]
    for env_id, task in TASKS.items():
        runs = [r for r in rows if r["env"] == env_id]
        if not runs:
            continue
        lines += [
            f"## {env_id} (threshold {task.threshold:g}, evaluation every "
            f"{task.every:,} env steps)",
            "",
            "| contender | runs | hits | median s | min s | max s | notes |",
            "|---|---|---|---|---|---|---|",
        ]
        medians = {}
        for name in dict.fromkeys(r["contender"] for r in runs):
            mine = [r for r in runs if r["contender"] == name]
            seconds = [r["seconds"] for r in mine]
            medians[name] = median(seconds)
            notes = sorted({r["note"] for r in mine if r["outcome"] != "hit"})
            lines.append(
                f"| `{name}` | {len(mine)} | {sum(r['outcome'] == 'hit' for r in mine)} | "
                f"{_seconds(medians[name])} | {_seconds(min(seconds))} | "
                f"{_seconds(max(seconds))} | {'; '.join(notes)} |"
            )
        ours = next((m for n, m in medians.items() if n.startswith("dqnlib:")), None)
        peers = [m for n, m in medians.items() if not n.startswith("dqnlib:")]
        if ours is not None and peers:
            best = min(peers)
            met = math.isfinite(ours) and (math.isinf(best) or ours / best <= 1 / 3)
            ratio = f"{ours / best:.2f}" if math.isfinite(best) else "no peer's median hit"
            verdict = "met" if met else "not met"
            lines += ["", f"Ours / best peer's median: {ratio} (goal at most 1/3: {verdict})."]
        lines.append("")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the missing (env, contender, seed) runs, one at a time, and rewrite the table."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.time_to_score",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--envs", nargs="+", default=list(TASKS), choices=list(TASKS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--limit", type=float, default=600.0, help="seconds per run")
    parser.add_argument("--ours", nargs="*", default=[], metavar="ENV=PRESET")
    parser.add_argument("--only", nargs="*", default=None, metavar="CONTENDER")
    parser.add_argument("--python", default=sys.executable, help="interpreter of the runs")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of every run")
    parser.add_argument("--raw", type=Path, default=RESULTS / "time_to_score_raw.csv")
    parser.add_argument("--out", type=Path, default=RESULTS / "time_to_score.md")
    args = parser.parse_args(argv)
    ours = dict(OURS)
    for text in args.ours:
        env_id, sep, preset = text.partition("=")
        if not sep or env_id not in TASKS:
            parser.error(f"--ours wants ENV=PRESET with ENV one of {list(TASKS)}, got {text!r}")
        ours[env_id] = preset
    done = {(r["env"], r["contender"], r["seed"]) for r in read_raw(args.raw)}
    for seed in range(args.seeds):
        for env_id in args.envs:
            names = contenders(env_id, ours)
            if args.only is not None:
                names = [n for n in names if n in args.only]
            turn = seed % len(names) if names else 0
            for name in names[turn:] + names[:turn]:
                if (env_id, name, seed) in done:
                    continue
                row = run_once(args.python, name, env_id, seed, args.limit, args.threads)
                append_raw(args.raw, row)
                print(
                    f"{env_id} {name} seed {seed}: {row['outcome']} "
                    f"{_seconds(row['seconds'])} s ({row['note']})",
                    flush=True,
                )
                args.out.write_text(table(read_raw(args.raw), args.limit) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
