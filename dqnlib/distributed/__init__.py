"""Distributed training, Ape-X style (Horgan et al. 2018): actors with their own epsilons
and worker-side priorities, replay shards holding the library's replays, and the library's
agent as the learner, under a replay-ratio rate control. ``SyncRun`` runs them in one
process; ``dqnlib train ENV --set distributed.actors=N`` trains through them.

Names are imported on first use, so that ``dqnlib.config`` can hold the settings section."""

from importlib import import_module
from typing import Any

_WHERE = {
    "ApeXActor": "actor",
    "Block": "blocks",
    "BlockSink": "blocks",
    "DistributedConfig": "settings",
    "DistributedTrainer": "trainer",
    "Progress": "sync",
    "RateControl": "rate",
    "ReplayShard": "shard",
    "ShardedLearner": "learner",
    "SyncRun": "sync",
    "actor_epsilons": "settings",
    "build_distributed_trainer": "trainer",
    "build_sync_run": "sync",
    "merge_batches": "learner",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'dqnlib.distributed' has no attribute {name!r}")
    return getattr(import_module(f"dqnlib.distributed.{_WHERE[name]}"), name)
