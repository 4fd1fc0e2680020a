"""The thesis' CartPole experiments, one command each (see docs/experiments.md)."""
