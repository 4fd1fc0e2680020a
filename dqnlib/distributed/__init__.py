"""Distributed training, Ape-X style (Horgan et al. 2018): actors with their own epsilons
and worker-side priorities, replay shards holding the library's replays, and the library's
agent as the learner, under a replay-ratio rate control. ``SyncRun`` runs them in one
process (tests, debugging)."""

from dqnlib.distributed.actor import ApeXActor
from dqnlib.distributed.blocks import Block, BlockSink
from dqnlib.distributed.learner import ShardedLearner, merge_batches
from dqnlib.distributed.rate import RateControl
from dqnlib.distributed.settings import DistributedConfig, actor_epsilons
from dqnlib.distributed.shard import ReplayShard
from dqnlib.distributed.sync import Progress, SyncRun, build_sync_run

__all__ = [
    "ApeXActor",
    "Block",
    "BlockSink",
    "DistributedConfig",
    "Progress",
    "RateControl",
    "ReplayShard",
    "ShardedLearner",
    "SyncRun",
    "actor_epsilons",
    "build_sync_run",
    "merge_batches",
]
