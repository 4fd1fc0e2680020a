"""dqnlib: the DQN family in PyTorch, built from small composable parts."""

__version__ = "0.1.0"
