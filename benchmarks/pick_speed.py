"""The picking env's speed, paired against another checkout's env in one run.

Steps the env with random actions in one process (resetting at episode ends), for the vector
observation and for one 84x84 camera, and alternates rounds between this checkout and
``--baseline`` (another checkout's root, e.g. a worktree of an older commit), so that a slow
spell of a shared machine falls on both sides. The goals of the Picking II issue: >= 1,500
vector steps/s and >= 200 with one camera.

    git worktree add /tmp/pick-old <commit>
    python -m benchmarks.pick_speed --baseline /tmp/pick-old --rounds 5

Writes ``benchmarks/results/pick_speed.csv`` (one row per round, side and observation) and
``pick_speed.json`` (medians, paired ratios, the machine record with the MuJoCo version and
the load average).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from benchmarks.machine import machine_record

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
CASES = {"vector": {"observation": "vector"}, "camera": {"observation": "image"}}
_MEASURE = """
import json, sys, time
import numpy as np
from dqnlib.envs.pick import PickEnv
kwargs, steps = json.loads(sys.argv[1]), int(sys.argv[2])
env = PickEnv(**kwargs)
rng = np.random.default_rng(0)
env.reset(seed=0)
actions = rng.integers(env.action_space.n, size=steps + 200)
for a in actions[:200]:  # warm-up
    env.step(int(a))
start = time.perf_counter()
for a in actions[200:]:
    _, _, terminated, truncated, _ = env.step(int(a))
    if terminated or truncated:
        env.reset()
print(json.dumps(steps / (time.perf_counter() - start)))
"""


def steps_per_second(checkout: Path, case: str, steps: int) -> float:
    """Env steps per second of ``checkout``'s env for ``case``, in a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(checkout), "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        [sys.executable, "-c", _MEASURE, json.dumps(CASES[case]), str(steps)],
        capture_output=True, text=True, env=env, check=True, cwd=checkout,
    )  # fmt: skip
    return float(result.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    """Measure both sides in alternating rounds and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the other checkout's root")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=3000, help="timed steps per measurement")
    args = parser.parse_args(argv)
    sides = {"this": ROOT, "baseline": args.baseline.resolve()}
    record = machine_record()
    rows = []
    for round_ in range(args.rounds):
        for case in CASES:
            for side, checkout in sides.items():
                rate = steps_per_second(checkout, case, args.steps)
                rows.append({"round": round_, "case": case, "side": side, "steps_per_s": rate})
                print(f"round {round_} {case:6s} {side:8s} {rate:8.0f} steps/s", flush=True)
    summary = {}
    for case in CASES:
        rates = {s: [r["steps_per_s"] for r in rows if r["case"] == case and r["side"] == s]
                 for s in sides}  # fmt: skip
        ratios = [a / b for a, b in zip(rates["this"], rates["baseline"], strict=True)]
        summary[case] = {
            "this_median": statistics.median(rates["this"]),
            "baseline_median": statistics.median(rates["baseline"]),
            "paired_ratio_median": statistics.median(ratios),
        }
    with contextlib.suppress(OSError):  # no load average on this platform
        record["load_average_at_end"] = list(os.getloadavg())
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / "pick_speed.csv", "w", newline="", encoding="utf-8") as out:
        writer = csv.DictWriter(out, fieldnames=["round", "case", "side", "steps_per_s"])
        writer.writeheader()
        writer.writerows(rows)
    (RESULTS / "pick_speed.json").write_text(
        json.dumps({"baseline": str(sides["baseline"]), "summary": summary, "machine": record},
                   indent=2) + "\n", encoding="utf-8",
    )  # fmt: skip
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
