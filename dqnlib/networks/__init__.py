"""Q-networks: torsos (feature extractors), heads, QNetwork and build_q_network."""

from dqnlib.networks.branching import BranchingHead
from dqnlib.networks.builder import bounds_input_scale, build_q_network
from dqnlib.networks.distributional import (
    ActionOutputs,
    CategoricalHead,
    ImplicitQuantileHead,
    QuantileHead,
    cosine_embedding,
    midpoint_fractions,
)
from dqnlib.networks.heads import DuelingHead, QHead
from dqnlib.networks.noisy import NoisyLinear, Resamplable, noisy_layers
from dqnlib.networks.q_network import QNetwork
from dqnlib.networks.torsos import ChannelsFirst, MLPTorso, NatureCNN, ScaleInputs, SmallCNN

__all__ = [
    "ActionOutputs",
    "BranchingHead",
    "CategoricalHead",
    "ChannelsFirst",
    "DuelingHead",
    "ImplicitQuantileHead",
    "MLPTorso",
    "NatureCNN",
    "NoisyLinear",
    "QHead",
    "QNetwork",
    "QuantileHead",
    "Resamplable",
    "ScaleInputs",
    "SmallCNN",
    "bounds_input_scale",
    "build_q_network",
    "cosine_embedding",
    "midpoint_fractions",
    "noisy_layers",
]
