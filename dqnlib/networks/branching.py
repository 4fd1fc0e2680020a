"""The action-branching head (Tavakoli et al. 2018) for ``MultiDiscrete`` actions."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from dqnlib.networks._checks import check_positive
from dqnlib.networks.heads import Aggregator, LinearFactory


def branch_counts(q_values: torch.Tensor) -> list[int]:
    """The real sub-actions per branch of branching Q-values ``[batch, D, N]``: the finite
    entries of the first row (short branches are padded with -inf).

    Args:
        q_values: a ``BranchingHead``'s output.
    """
    return torch.isfinite(q_values[0]).sum(dim=-1).tolist()


class BranchingHead(nn.Module):
    """Features ``[batch, in_features]`` -> Q-values ``[batch, D, N]``: one branch per action
    dimension d with ``branches[d]`` sub-actions, N = max(branches).

    Branching Dueling Q-network: one state value V(s) shared by all branches and one
    advantage stream per branch, Q_d(s, a_d) = V(s) + A_d(s, a_d) - mean_a A_d(s, a) (or the
    max with ``aggregator="max"``); ``dueling=False`` drops V (Q_d = A_d). Each stream is one
    ``linear`` layer over the shared features. Branches with fewer than N sub-actions are
    padded with -inf, so an argmax over the last dim is always a real sub-action.

    Args:
        in_features: the size of the torso's features.
        branches: the sub-actions of each action dimension (a MultiDiscrete space's ``nvec``).
        dueling: whether the branches share a state value V(s).
        aggregator: ``"mean"`` or ``"max"``, what is taken off each branch's advantages.
        linear: the layer of each stream (``nn.Linear``, or a noisy layer).
    """

    def __init__(
        self,
        in_features: int,
        branches: Sequence[int],
        *,
        dueling: bool = True,
        aggregator: Aggregator = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        check_positive("in_features", in_features)
        self.branches = [int(n) for n in branches]
        if not self.branches:
            raise ValueError("BranchingHead needs at least one branch")
        for n in self.branches:
            check_positive("branches", n)
        if aggregator not in ("mean", "max"):
            raise ValueError(f"aggregator must be 'mean' or 'max', got {aggregator!r}")
        self.aggregator = aggregator
        self.value = linear(in_features, 1) if dueling else None
        self.advantages = nn.ModuleList(linear(in_features, n) for n in self.branches)
        self.width = max(self.branches)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Q-values ``[batch, D, N]``.

        Args:
            features: the torso's features ``[batch, in_features]``.
        """
        value = self.value(features) if self.value is not None else None
        out = []
        for stream in self.advantages:
            q = stream(features)
            if value is not None:
                base = q.mean(1, keepdim=True) if self.aggregator == "mean" else q.amax(1, True)
                q = value + q - base
            if q.shape[1] < self.width:
                pad = q.new_full((q.shape[0], self.width - q.shape[1]), float("-inf"))
                q = torch.cat([q, pad], dim=1)
            out.append(q)
        return torch.stack(out, dim=1)
