"""Q-networks: torsos (feature extractors), heads, QNetwork and build_q_network."""

from dqnlib.networks.builder import bounds_input_scale, build_q_network
from dqnlib.networks.heads import DuelingHead, QHead
from dqnlib.networks.q_network import QNetwork
from dqnlib.networks.torsos import ChannelsFirst, MLPTorso, NatureCNN, ScaleInputs, SmallCNN

__all__ = [
    "ChannelsFirst",
    "DuelingHead",
    "MLPTorso",
    "NatureCNN",
    "QHead",
    "QNetwork",
    "ScaleInputs",
    "SmallCNN",
    "bounds_input_scale",
    "build_q_network",
]
