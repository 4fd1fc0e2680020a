"""Experience replay: storage + sampler (+ n-step accumulator), and the partitioned memory."""

from dqnlib.replay.buffer import Batch, ReplayBuffer
from dqnlib.replay.frame_storage import FrameStorage
from dqnlib.replay.nstep import NStepAccumulator
from dqnlib.replay.partitioned import Partition, PartitionedReplay, route_flag, route_terminated
from dqnlib.replay.samplers import PrioritizedSampler, Sampler, UniformSampler
from dqnlib.replay.storage import ArrayStorage, SingleAddStorage, Storage
from dqnlib.replay.sum_tree import SumTree, SumTreeBase, sum_tree_backend

__all__ = [
    "ArrayStorage",
    "Batch",
    "FrameStorage",
    "NStepAccumulator",
    "Partition",
    "PartitionedReplay",
    "PrioritizedSampler",
    "ReplayBuffer",
    "Sampler",
    "SingleAddStorage",
    "Storage",
    "SumTree",
    "SumTreeBase",
    "UniformSampler",
    "route_flag",
    "route_terminated",
    "sum_tree_backend",
]
