"""A throughput model of a distributed run: which side bounds N actors and M shards.

``bound`` is the closed form: each side's ceiling in env steps per second (the actors, the
learner at the replay ratio, the shards' inserts and sampling, the network), with processes
sharing the machine's cores when there are more processes than cores; the smallest ceiling
bounds the run. ``simulate`` steps the same parts through time with the rate control's
backpressure and whole blocks, which the closed form leaves out.

``python -m benchmarks.distributed_model`` calibrates the model on this machine from
``results/quick-distributed_summary.csv`` (the distributed benchmark) and prints the
predictions beside the measurements, then the same model for machines it cannot measure.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


@dataclass(frozen=True)
class Rates:
    """What each part manages alone on a core of its own."""

    actor_steps_per_s: float
    """Env steps per second of one actor (env, acting, building and sending blocks)."""
    learner_updates_per_s: float
    """Gradient updates per second of the learner (batch conversion included)."""
    shard_inserts_per_s: float = math.inf
    """Transitions per second one shard stores."""
    shard_rows_per_s: float = math.inf
    """Rows per second one shard samples for the learner."""
    transition_bytes: float = 64.0
    """Bytes per transition on the wire (after compression)."""
    bandwidth_bytes_per_s: float = math.inf
    """Bytes per second between the actors and the shards (inf: one machine)."""
    cores: float = math.inf
    """Cores shared by the learner and the actors (inf: one core each)."""


def ceilings(
    rates: Rates, actors: int, shards: int, ratio: float, batch_size: int
) -> dict[str, float]:
    """Each side's ceiling in env steps per second (``ratio``: updates per env step; 0: no
    learning)."""
    processes = actors + (1 if ratio > 0 else 0)
    share = min(1.0, rates.cores / processes)  # the core each process gets
    out = {
        "actors": actors * rates.actor_steps_per_s * share,
        "shard inserts": shards * rates.shard_inserts_per_s,
        "network": rates.bandwidth_bytes_per_s / rates.transition_bytes,
    }
    if ratio > 0:
        out["learner"] = rates.learner_updates_per_s * share / ratio
        out["shard sampling"] = shards * rates.shard_rows_per_s / (ratio * batch_size)
    return out


def bound(
    rates: Rates, actors: int, shards: int = 1, ratio: float = 1.0, batch_size: int = 64
) -> tuple[float, str]:
    """Env steps per second of the run and the side that bounds it."""
    sides = ceilings(rates, actors, shards, ratio, batch_size)
    side = min(sides, key=sides.__getitem__)
    return sides[side], side


def simulate(
    rates: Rates,
    actors: int,
    ratio: float,
    *,
    block: int = 50,
    lead: int | None = None,
    seconds: float = 20.0,
    dt: float = 1e-3,
) -> tuple[float, float]:
    """Env steps and updates per second of ``actors`` actors and a learner stepped every
    ``dt`` seconds: an actor's block counts when whole, an actor waits while the env steps
    are ``lead`` (default 2 x actors x block) ahead of what the updates cover, the learner
    while it is not behind ``ratio``; waiting processes free their share of the cores."""
    lead = 2 * actors * block if lead is None else lead
    partial = [0.0] * actors
    env_steps, updates, t = 0, 0.0, 0.0
    while t < seconds:
        actors_go = ratio <= 0 or env_steps < updates / ratio + lead
        learner_go = ratio > 0 and updates < ratio * env_steps
        running = actors * actors_go + learner_go
        share = min(1.0, rates.cores / running) if running else 0.0
        if actors_go:
            for i in range(actors):
                partial[i] += rates.actor_steps_per_s * share * dt
                if partial[i] >= block:
                    env_steps += block
                    partial[i] -= block
        if learner_go:
            updates = min(updates + rates.learner_updates_per_s * share * dt, ratio * env_steps)
        t += dt
    return env_steps / seconds, updates / seconds


def _medians(path: Path) -> dict[tuple[str, str, str], float]:
    with path.open() as handle:
        return {
            (r["comparison"], r["contender"], r["metric"]): float(r["median"])
            for r in csv.DictReader(handle)
            if r["median"]
        }


def calibrate(medians: dict[tuple[str, str, str], float], cores: float) -> Rates:
    """Rates from the benchmark: an actor's rate from one Ray actor collecting, the
    learner's from the single process (env steps/s learning against collecting: the
    difference of their inverses is the update's cost per env step)."""
    actor = medians[("distributed_collect", "ray-1", "env_steps_per_s")]
    collect = medians[("distributed_collect", "single", "env_steps_per_s")]
    learn = medians[("distributed_learning", "single", "env_steps_per_s")]
    ratio = medians[("distributed_learning", "single", "updates_per_s")] / learn
    learner = ratio / (1 / learn - 1 / collect)
    return Rates(actor_steps_per_s=actor, learner_updates_per_s=learner, cores=cores)


def compare_with_measured(
    medians: dict[tuple[str, str, str], float], rates: Rates
) -> list[dict[str, object]]:
    """Each Ray run of the benchmark, measured beside the model's bound and simulation."""
    rows: list[dict[str, object]] = []
    for comparison in ("distributed_learning", "distributed_collect"):
        for n in (1, 2, 4, 8):
            measured = medians.get((comparison, f"ray-{n}", "env_steps_per_s"))
            if measured is None:
                continue
            ratio = 0.0
            if comparison == "distributed_learning":
                ratio = medians[(comparison, f"ray-{n}", "updates_per_s")] / measured
            value, side = bound(rates, n, ratio=ratio)
            simulated, _ = simulate(rates, n, ratio, seconds=5.0)
            rows.append(
                {
                    "comparison": comparison,
                    "actors": n,
                    "measured": round(measured),
                    "bound": round(value),
                    "bounded_by": side,
                    "simulated": round(simulated),
                }
            )
    return rows


def costs(medians: dict[tuple[str, str, str], float], rates: Rates) -> list[dict[str, object]]:
    """Microseconds per env step collecting (one process, one Ray actor: their difference
    is what the Ray path adds per transition) and per update (the learner)."""
    single = 1e6 / medians[("distributed_collect", "single", "env_steps_per_s")]
    actor = 1e6 / rates.actor_steps_per_s
    return [
        {"what": "collect_single_us", "us": round(single, 1)},
        {"what": "collect_ray_actor_us", "us": round(actor, 1)},
        {"what": "ray_overhead_us", "us": round(actor - single, 1)},
        {"what": "update_us", "us": round(1e6 / rates.learner_updates_per_s, 1)},
    ]


def write_rows(rows: list[dict[str, object]], path: Path) -> None:
    """The rows as a CSV file (the docs' figures read it)."""
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def main(argv: Sequence[str] | None = None) -> int:
    """Calibrate on the benchmark's figures (or take the rates given) and print the model:
    beside the measurements, and for ``--actors`` on ``--cores`` cores."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.distributed_model", description=__doc__
    )
    parser.add_argument("--summary", type=Path, default=RESULTS / "quick-distributed_summary.csv")
    parser.add_argument("--cores", type=float, default=2.0, help="cores of the machine(s)")
    parser.add_argument("--actor-rate", type=float, help="env steps/s of one actor")
    parser.add_argument("--learner-rate", type=float, help="updates/s of the learner")
    parser.add_argument("--bytes", type=float, default=64.0, help="bytes per transition")
    parser.add_argument("--bandwidth", type=float, default=math.inf, help="bytes/s to shards")
    parser.add_argument("--ratio", type=float, default=1.0, help="updates per env step")
    parser.add_argument("--actors", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--shards", type=int, default=1)
    parser.add_argument(
        "--out",
        type=Path,
        default=RESULTS / "quick-distributed_model.csv",
        help="where the comparison with the benchmark goes",
    )
    args = parser.parse_args(argv)
    medians = _medians(args.summary) if args.summary.exists() else {}
    rates = calibrate(medians, args.cores) if medians else Rates(0.0, 0.0, cores=args.cores)
    rates = replace(
        rates,
        transition_bytes=args.bytes,
        bandwidth_bytes_per_s=args.bandwidth,
        actor_steps_per_s=args.actor_rate or rates.actor_steps_per_s,
        learner_updates_per_s=args.learner_rate or rates.learner_updates_per_s,
    )
    if not rates.actor_steps_per_s or not rates.learner_updates_per_s:
        parser.error("no benchmark summary: give --actor-rate and --learner-rate")
    print(
        f"rates: actor {rates.actor_steps_per_s:.0f} env steps/s, learner "
        f"{rates.learner_updates_per_s:.0f} updates/s, {args.cores:g} cores"
    )
    if medians:
        rows = compare_with_measured(medians, replace(rates, cores=2.0))
        print("| run | actors | measured env steps/s | bound | bounded by | simulated |")
        print("|---|---|---|---|---|---|")
        for row in rows:
            print("| " + " | ".join(str(v) for v in row.values()) + " |")
        write_rows(rows, args.out)
        per_step = costs(medians, rates)
        write_rows(per_step, args.out.with_name(args.out.stem + "_costs.csv"))
        print(per_step)
        print(f"-> {args.out}\n")
    print("| actors | shards | bound env steps/s | bounded by | simulated env steps/s |")
    print("|---|---|---|---|---|")
    for n in args.actors:
        value, side = bound(rates, n, args.shards, args.ratio)
        simulated, _ = simulate(rates, n, args.ratio, seconds=5.0)
        print(f"| {n} | {args.shards} | {value:.0f} | {side} | {simulated:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
