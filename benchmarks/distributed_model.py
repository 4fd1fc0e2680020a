"""A throughput model of a distributed run: which side bounds N actors and M shards.

``bound`` is the closed form. Each env step costs CPU on three sides: ``1 / a`` seconds in
an actor (env, acting, building and sending its block), ``o`` in the learner's process
(taking in its block: header, shard insert call) and ``r / L`` there too for the updates the
replay ratio ``r`` asks for. Each process gets at most one core, all of them together the
machine's cores, and the shards and the network have ceilings of their own; the smallest
ceiling bounds the run. ``simulate`` steps the same parts through time with the rate
control's backpressure and whole blocks, which the closed form leaves out.

``python -m benchmarks.distributed_model`` calibrates ``a``, ``o`` and ``L`` on three of the
distributed benchmark's runs (``results/quick-distributed_summary.csv``), checks the model on
the others, writes both to ``results/quick-distributed_model*.csv`` and prints the model for
the machine its flags describe.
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
    """What each part costs or manages."""

    actor_steps_per_s: float
    """Env steps per second of one actor on a core of its own."""
    learner_updates_per_s: float
    """Updates per second of the learner on a core of its own (fetching batches included)."""
    receive_s: float = 0.0
    """Seconds of the learner's process per env step taken in (its block's share)."""
    shard_inserts_per_s: float = math.inf
    """Transitions per second one shard stores."""
    shard_rows_per_s: float = math.inf
    """Rows per second one shard samples for the learner."""
    transition_bytes: float = 64.0
    """Bytes per transition on the wire (after compression)."""
    bandwidth_bytes_per_s: float = math.inf
    """Bytes per second between the actors and the shards (inf: one machine)."""
    cores: float = math.inf
    """Cores shared by all processes (inf: a core each)."""


def ceilings(
    rates: Rates, actors: int, shards: int, ratio: float, batch_size: int
) -> dict[str, float]:
    """Each side's ceiling in env steps per second (``ratio``: updates per env step; 0: no
    learning)."""
    learner_s = rates.receive_s + (ratio / rates.learner_updates_per_s if ratio > 0 else 0.0)
    actor_s = 1.0 / rates.actor_steps_per_s
    out = {
        "actors": actors * rates.actor_steps_per_s,
        "learner": 1.0 / learner_s if learner_s > 0 else math.inf,
        "cores": rates.cores / (learner_s + actor_s),
        "shard inserts": shards * rates.shard_inserts_per_s,
        "network": rates.bandwidth_bytes_per_s / rates.transition_bytes,
    }
    if ratio > 0:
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
    ``dt`` seconds: an actor's block counts when whole and costs the learner's process
    ``receive_s`` per env step before it updates; the actors wait while two blocks each are
    not yet taken in, or the env steps are ``lead`` (default 2 x actors x block) ahead of
    what the updates cover; the learner waits while it is not behind ``ratio`` and nothing
    is to be taken in; busy processes share the cores, at most one each."""
    lead = 2 * actors * block if lead is None else lead
    partial = [0.0] * actors
    env_steps, waiting, updates, t = 0.0, 0.0, 0.0, 0.0  # waiting: steps not yet taken in
    while t < seconds:
        in_flight_full = waiting >= 2 * actors * block  # two blocks each, not taken in yet
        ahead = ratio > 0 and env_steps + waiting >= updates / ratio + lead
        actors_go = not in_flight_full and not ahead
        learner_go = waiting > 0 or (ratio > 0 and updates < ratio * env_steps)
        running = actors * actors_go + learner_go
        share = min(1.0, rates.cores / running) if running else 0.0
        if actors_go:
            for i in range(actors):
                partial[i] += rates.actor_steps_per_s * share * dt
                if partial[i] >= block:
                    partial[i] -= block
                    waiting += block
        budget = share * dt if learner_go else 0.0
        if rates.receive_s > 0:
            taken = min(waiting, budget / rates.receive_s)
            budget -= taken * rates.receive_s
        else:
            taken = waiting
        waiting -= taken
        env_steps += taken
        if ratio > 0 and budget > 0:
            updates = min(updates + rates.learner_updates_per_s * budget, ratio * env_steps)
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
    """``a``, ``o`` and ``L`` from three Ray runs: one actor collecting (the actor bounds it:
    ``a``), two actors collecting (the learner's process bounds it, taking in blocks: ``o``),
    one actor learning (the learner bounds it: ``L`` from what is left of its second)."""

    def rate(comparison: str, contender: str, metric: str = "env_steps_per_s") -> float:
        return medians[(comparison, contender, metric)]

    actor = rate("distributed_collect", "ray-1")
    receive = 1.0 / rate("distributed_collect", "ray-2")
    steps = rate("distributed_learning", "ray-1")
    ratio = rate("distributed_learning", "ray-1", "updates_per_s") / steps
    learner = ratio / (1.0 / steps - receive)
    return Rates(actor, learner, receive_s=receive, cores=cores)


CALIBRATION = {("distributed_collect", 1), ("distributed_collect", 2), ("distributed_learning", 1)}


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
                    "used_to_calibrate": (comparison, n) in CALIBRATION,
                }
            )
    return rows


def costs(medians: dict[tuple[str, str, str], float], rates: Rates) -> list[dict[str, object]]:
    """Microseconds per env step and per update: collecting in one process and in a Ray
    actor, taking a block's step in on the learner's side, and an update in one process
    (from its learning and collecting runs) and on Ray (``L``)."""

    def rate(comparison: str, metric: str = "env_steps_per_s") -> float:
        return medians[(comparison, "single", metric)]

    collect = 1e6 / rate("distributed_collect")
    learn = 1e6 / rate("distributed_learning")
    ratio = rate("distributed_learning", "updates_per_s") / rate("distributed_learning")
    rows = {
        "collect_single_us": collect,
        "collect_ray_actor_us": 1e6 / rates.actor_steps_per_s,
        "receive_ray_us": 1e6 * rates.receive_s,
        "update_single_us": (learn - collect) / ratio,
        "update_ray_us": 1e6 / rates.learner_updates_per_s,
    }
    return [{"what": name, "us": round(value, 1)} for name, value in rows.items()]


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
