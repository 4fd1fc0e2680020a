"""Distributed training, Ape-X style (Horgan et al. 2018): actors with their own epsilons
and worker-side priorities, replay shards holding the library's replays, and the library's
agent as the learner, under a replay-ratio rate control. ``SyncRun`` runs them in one
process; ``dqnlib train ENV --set distributed.actors=N`` trains through them. The settings
section is ``dqnlib.config.DistributedConfig``."""

from typing import Any

from dqnlib._moved import moved_name
from dqnlib.config.running import DistributedConfig, actor_epsilons
from dqnlib.distributed.actor import ApeXActor
from dqnlib.distributed.blocks import Block, BlockSink
from dqnlib.distributed.learner import ShardedLearner, merge_batches
from dqnlib.distributed.rate import RateControl
from dqnlib.distributed.shard import ReplayShard
from dqnlib.distributed.source import DistributedSource, build_distributed_trainer
from dqnlib.distributed.sync import Progress, SyncRun, build_sync_run

__all__ = [
    "ApeXActor",
    "Block",
    "BlockSink",
    "DistributedConfig",
    "DistributedSource",
    "Progress",
    "RateControl",
    "ReplayShard",
    "ShardedLearner",
    "SyncRun",
    "actor_epsilons",
    "build_distributed_trainer",
    "build_sync_run",
    "merge_batches",
]


def __getattr__(name: str) -> Any:
    """``DistributedTrainer``, the second trainer class of 0.2 (now the one ``Trainer``)."""
    return moved_name(__name__, name)
