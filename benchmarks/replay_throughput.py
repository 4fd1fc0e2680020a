"""Replay comparisons: adds/s, uniform and prioritized batches/s, capacity scaling, partitions."""

from __future__ import annotations

from benchmarks import replay_ours as ours
from benchmarks import replay_peers as peers
from benchmarks.budgets import Budget
from benchmarks.harness import Comparison, Contender
from benchmarks.replay_data import make_transitions

ADDS = {"adds_per_s": "transitions/s"}
BATCHES = {"batches_per_s": "batches of 64/s"}


def _label(capacity: int) -> str:
    return f"{capacity // 1_000_000}M" if capacity % 1_000_000 == 0 else f"{capacity // 1_000}k"


def comparisons(budget: Budget) -> list[Comparison]:
    """The replay comparisons at the sizes of `budget`."""
    capacity = budget.replay_capacity
    adds = make_transitions(budget.replay_adds)
    full = make_transitions(capacity)
    n = budget.replay_samples
    largest = make_transitions(max(budget.scaling_capacities))
    shown = _label(capacity)

    def scaling(prioritized: bool) -> list[Contender]:
        kind = "prioritized" if prioritized else "uniform"
        return [
            Contender(
                f"{kind}@{_label(c)}",
                ours.ours_sample(c, _prefix(largest, c), n, prioritized=prioritized),
            )
            for c in budget.scaling_capacities
        ]

    smallest = _label(min(budget.scaling_capacities))
    return [
        Comparison(
            "replay_add",
            f"Adding one transition per call (obs dim 4, capacity {shown}).",
            ADDS,
            [
                Contender("dqnlib", ours.ours_add(capacity, adds)),
                Contender("sb3", peers.sb3_add(capacity, adds)),
                Contender("tianshou", peers.tianshou_add(capacity, adds)),
                Contender("torchrl", peers.torchrl_add(capacity, adds)),
            ],
            reference="dqnlib",
        ),
        Comparison(
            "replay_sample_uniform",
            f"Uniform sample of 64 from a full {shown} buffer (obs dim 4).",
            BATCHES,
            [
                Contender("dqnlib", ours.ours_sample(capacity, full, n)),
                Contender("sb3", peers.sb3_sample(capacity, full, n)),
                Contender("tianshou", peers.tianshou_sample(capacity, full, n, False)),
                Contender("torchrl", peers.torchrl_sample(capacity, full, n, False)),
            ],
            reference="dqnlib",
        ),
        Comparison(
            "replay_prioritized",
            f"Prioritized sample of 64 plus a priority update, full {shown} buffer "
            "(alpha 0.6, beta 0.4).",
            BATCHES,
            [
                Contender("dqnlib", ours.ours_sample(capacity, full, n, prioritized=True)),
                Contender(
                    "dqnlib-numpy-tree",
                    ours.ours_sample(capacity, full, n, prioritized=True, backend="numpy"),
                ),
                Contender("tianshou", peers.tianshou_sample(capacity, full, n, True)),
                Contender("torchrl", peers.torchrl_sample(capacity, full, n, True)),
            ],
            reference="dqnlib",
        ),
        Comparison(
            "replay_scaling_uniform",
            f"dqnlib uniform sample cost vs capacity; ratio = cost here / cost at {smallest}.",
            BATCHES,
            scaling(prioritized=False),
            reference=f"uniform@{smallest}",
        ),
        Comparison(
            "replay_scaling_prioritized",
            "dqnlib prioritized sample + update cost vs capacity; ratio = cost here / cost at "
            f"{smallest} (logarithmic growth is the goal).",
            BATCHES,
            scaling(prioritized=True),
            reference=f"prioritized@{smallest}",
        ),
        Comparison(
            "replay_partitioned",
            f"dqnlib sampling with a partitioned memory vs one uniform buffer ({shown} in all); "
            "ratio = partitioned cost / uniform cost (goal <= 1.3).",
            BATCHES,
            [
                Contender("uniform", ours.ours_sample(capacity, full, n)),
                Contender("partitioned-2", ours.ours_partitioned_sample(capacity, full, n, 2)),
                Contender("partitioned-4", ours.ours_partitioned_sample(capacity, full, n, 4)),
            ],
            reference="uniform",
        ),
    ]


def _prefix(data, n: int):
    """The first `n` transitions of `data`."""
    from dataclasses import fields, replace

    return replace(data, **{f.name: getattr(data, f.name)[:n] for f in fields(data)})
