"""dqnlib: the DQN family in PyTorch, built from small composable parts.

Importing dqnlib registers its environments with gymnasium (``dqnlib/Pick-v0``,
``dqnlib/PickImage-v0``) without importing MuJoCo.
"""

from dqnlib.agent import DQNAgent, UpdateStats
from dqnlib.envs import register_envs
from dqnlib.exploration import EpsilonGreedy, RandomEpisodes, epsilon_greedy, greedy
from dqnlib.losses import huber_loss, mse_loss
from dqnlib.networks import DuelingHead, QHead, QNetwork, build_q_network
from dqnlib.replay import (
    Batch,
    Partition,
    PartitionedReplay,
    PrioritizedSampler,
    ReplayBuffer,
    UniformSampler,
)
from dqnlib.schedules import Constant, Exponential, Linear, Piecewise
from dqnlib.target_update import HardUpdate, PolyakUpdate
from dqnlib.targets import DoubleDQNTarget, DQNTarget, double_dqn_target, dqn_target

__version__ = "0.1.0"

register_envs()

__all__ = [
    "Batch",
    "Constant",
    "DQNAgent",
    "DQNTarget",
    "DoubleDQNTarget",
    "DuelingHead",
    "EpsilonGreedy",
    "Exponential",
    "HardUpdate",
    "Linear",
    "Partition",
    "PartitionedReplay",
    "Piecewise",
    "PolyakUpdate",
    "PrioritizedSampler",
    "QHead",
    "QNetwork",
    "RandomEpisodes",
    "ReplayBuffer",
    "UniformSampler",
    "UpdateStats",
    "build_q_network",
    "double_dqn_target",
    "dqn_target",
    "epsilon_greedy",
    "greedy",
    "huber_loss",
    "mse_loss",
    "register_envs",
]
