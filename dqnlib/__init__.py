"""dqnlib: the DQN family in PyTorch, built from small composable parts.

Importing dqnlib registers its environments with gymnasium (``dqnlib/Pick-v1``,
``dqnlib/PickImage-v1``, ``dqnlib/PickImageProprio-v1``) without importing MuJoCo.
"""

from dqnlib import _moved
from dqnlib._version import __version__ as __version__
from dqnlib.agents import DQNAgent, LearnResult, QActor, QLearner, UpdateStats
from dqnlib.collector import Collector
from dqnlib.envs import register_envs
from dqnlib.episodes import EpisodeRecord
from dqnlib.exploration import (
    EpsilonGreedy,
    Exploration,
    QValues,
    RandomEpisodes,
    epsilon_greedy,
    greedy,
)
from dqnlib.launch import build_trainer
from dqnlib.math.losses import huber_loss, mse_loss
from dqnlib.math.targets import DoubleDQNTarget, DQNTarget, double_dqn_target, dqn_target
from dqnlib.networks import DuelingHead, QHead, QNetwork, build_q_network
from dqnlib.presets import resolve_config
from dqnlib.registry import builtins as _builtins  # registers the library's own parts by name
from dqnlib.registry import register
from dqnlib.replay import (
    Batch,
    NStepInlet,
    Partition,
    PartitionedReplay,
    PrioritizedSampler,
    Replay,
    ReplayBuffer,
    UniformSampler,
)
from dqnlib.rules.td import TDRule
from dqnlib.schedules import Constant, Exponential, Linear, Piecewise
from dqnlib.target_update import HardUpdate, PolyakUpdate
from dqnlib.update_rule import RuleOutput, TensorBatch, UpdateRule

del _builtins

_moved.install()

register_envs()


__all__ = [
    "Batch",
    "Collector",
    "Constant",
    "DQNAgent",
    "DQNTarget",
    "DoubleDQNTarget",
    "DuelingHead",
    "EpisodeRecord",
    "EpsilonGreedy",
    "Exploration",
    "Exponential",
    "HardUpdate",
    "LearnResult",
    "Linear",
    "NStepInlet",
    "Partition",
    "PartitionedReplay",
    "Piecewise",
    "PolyakUpdate",
    "PrioritizedSampler",
    "QActor",
    "QHead",
    "QLearner",
    "QNetwork",
    "QValues",
    "RandomEpisodes",
    "Replay",
    "ReplayBuffer",
    "RuleOutput",
    "TDRule",
    "TensorBatch",
    "UniformSampler",
    "UpdateRule",
    "UpdateStats",
    "build_q_network",
    "build_trainer",
    "double_dqn_target",
    "dqn_target",
    "epsilon_greedy",
    "greedy",
    "huber_loss",
    "mse_loss",
    "register",
    "register_envs",
    "resolve_config",
]
