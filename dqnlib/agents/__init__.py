"""Agents as two types: ``QActor`` acts (network and exploration), ``QLearner`` learns
(optimizer, target network, update rule); ``DQNAgent`` pairs them over one network with a
replay to sample from."""

from dqnlib.agents.actor import QActor
from dqnlib.agents.dqn_agent import DQNAgent
from dqnlib.agents.learner import LearnResult, QLearner, UpdateStats, clip_grad_norm, tensor_batch

__all__ = [
    "DQNAgent",
    "LearnResult",
    "QActor",
    "QLearner",
    "UpdateStats",
    "clip_grad_norm",
    "tensor_batch",
]
