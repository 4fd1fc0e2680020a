"""Benchmarks of dqnlib against its peers (Stable-Baselines3, Tianshou, TorchRL).

Run with ``python -m benchmarks run --suite quick|full [--only NAME]``; see benchmarks/README.md.
"""
