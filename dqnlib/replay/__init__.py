"""Experience replay: storage + sampler behind one door (`extend`), the n-step accumulator
and its inlet for hand-stepped envs, and the partitioned memory with its router."""

from dqnlib.replay.batch import Batch
from dqnlib.replay.buffer import ReplayBuffer
from dqnlib.replay.entry_frames import EntryFrameStorage
from dqnlib.replay.frame_storage import FrameStorage
from dqnlib.replay.inlet import NStepInlet
from dqnlib.replay.nstep import NStepAccumulator
from dqnlib.replay.partition import Partition, Route, route_flag, route_none, route_terminated
from dqnlib.replay.partitioned import PartitionedReplay
from dqnlib.replay.protocol import Replay, TransitionSink
from dqnlib.replay.routing import PartitionRouter
from dqnlib.replay.samplers import PrioritizedSampler, Sampler, UniformSampler
from dqnlib.replay.storage import ArrayStorage, SingleAddStorage, Storage
from dqnlib.replay.sum_tree import SumTree, SumTreeBase, sum_tree_backend

__all__ = [
    "ArrayStorage",
    "Batch",
    "EntryFrameStorage",
    "FrameStorage",
    "NStepAccumulator",
    "NStepInlet",
    "Partition",
    "PartitionRouter",
    "PartitionedReplay",
    "PrioritizedSampler",
    "Replay",
    "ReplayBuffer",
    "Route",
    "Sampler",
    "SingleAddStorage",
    "Storage",
    "SumTree",
    "SumTreeBase",
    "TransitionSink",
    "UniformSampler",
    "route_flag",
    "route_none",
    "route_terminated",
    "sum_tree_backend",
]
