"""Bytes per transition between an actor and a shard, as sent and with lz4: CartPole's
vector, and the picking arm's wrist camera (one 84x84 grayscale frame), each from blocks
the library's actor made.

``python -m benchmarks.distributed_bytes`` writes ``results/distributed_bytes.csv``.
"""

from __future__ import annotations

import argparse
import csv
import time
from collections.abc import Sequence
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
CASES = {
    "CartPole-v1": ("CartPole-v1", []),
    "Pick camera RGB": ("dqnlib/Pick-v1", ['env_kwargs={"observation": "image"}']),
}


def measure(env_id: str, overrides: list[str], transitions: int) -> dict[str, float]:
    """Bytes per transition of ``transitions`` rows sent as they are and lz4-packed, and the
    seconds per transition that packing and unpacking cost."""
    from dqnlib.distributed.actor import ApeXActor
    from dqnlib.distributed.packing import pack, unpack, wire_bytes
    from dqnlib.presets import resolve_config

    config = resolve_config(env_id, None, seed=0, overrides=["replay.partitions=[]", *overrides])
    actor = ApeXActor(config, 0, 1.0, block_size=transitions)
    block = actor.collect()
    actor.close()
    rows = len(block)
    started = time.perf_counter()
    packed = pack(block.transitions, "lz4")
    packing = time.perf_counter() - started
    started = time.perf_counter()
    unpack(packed)
    unpacking = time.perf_counter() - started
    return {
        "rows": rows,
        "raw_bytes": wire_bytes(block.transitions) / rows,
        "lz4_bytes": wire_bytes(packed) / rows,
        "pack_us": 1e6 * packing / rows,
        "unpack_us": 1e6 * unpacking / rows,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Measure every case and write the CSV."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.distributed_bytes")
    parser.add_argument("--transitions", type=int, default=500)
    parser.add_argument("--out", type=Path, default=RESULTS / "distributed_bytes.csv")
    args = parser.parse_args(argv)
    rows = []
    for name, (env_id, overrides) in CASES.items():
        found = measure(env_id, overrides, args.transitions)
        rows.append({"case": name, **{k: round(v, 2) for k, v in found.items()}})
        print(rows[-1])
    with args.out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
