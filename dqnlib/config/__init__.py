"""Typed, validated configuration as data: one dataclass per section, built from nested dicts.

The package imports no runtime part of dqnlib: sections are plain data, each field declared
once (``fields``: type, constraint, default and doc) and checked by its section's
``validate``; choices between parts are registered names (``PartSpec``), resolved by
``dqnlib.builders``. ``learning`` holds what learns (network, agent, returns, replay,
exploration), ``running`` how a run goes (train, eval, early_stop, checkpoint, divergence,
distributed), ``run`` the whole ``Config``.
"""

from dqnlib.config.base import ConfigError, PartSpec, check, read_json_object
from dqnlib.config.learning import (
    AgentConfig,
    ExplorationConfig,
    NetworkConfig,
    PartitionConfig,
    ReplayConfig,
    ReturnsConfig,
    SequenceConfig,
)
from dqnlib.config.offline import OfflineConfig
from dqnlib.config.parse import merge, parse_override
from dqnlib.config.run import MAX_SEED, Config, config_from_dict
from dqnlib.config.running import (
    CheckpointConfig,
    DistributedConfig,
    DivergenceConfig,
    EarlyStopConfig,
    EvalConfig,
    TrainConfig,
    actor_epsilons,
)

__all__ = [
    "MAX_SEED",
    "AgentConfig",
    "CheckpointConfig",
    "Config",
    "ConfigError",
    "DistributedConfig",
    "DivergenceConfig",
    "EarlyStopConfig",
    "EvalConfig",
    "ExplorationConfig",
    "NetworkConfig",
    "OfflineConfig",
    "PartSpec",
    "PartitionConfig",
    "ReplayConfig",
    "ReturnsConfig",
    "SequenceConfig",
    "TrainConfig",
    "actor_epsilons",
    "check",
    "config_from_dict",
    "merge",
    "parse_override",
    "read_json_object",
]
