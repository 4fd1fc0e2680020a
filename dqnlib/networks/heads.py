"""Heads: features [batch, in_features] -> Q-values [batch, n_actions]."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import torch
from torch import nn

from dqnlib.networks._checks import check_positive

Aggregator = Literal["mean", "max"]
LinearFactory = Callable[[int, int], nn.Module]
"""``(in_features, out_features) -> module``: ``nn.Linear`` or a noisy layer."""


class QHead(nn.Module):
    """A single linear layer (``linear``: ``nn.Linear`` or a noisy layer) producing one
    Q-value per action.

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        linear: The layer factory ``(in_features, out_features) -> module``; default ``nn.Linear``.

    Raises:
        ValueError: If a size is not a positive int.
    """

    def __init__(self, in_features: int, n_actions: int, linear: LinearFactory = nn.Linear) -> None:
        super().__init__()
        check_positive("in_features", in_features)
        check_positive("n_actions", n_actions)
        self.linear = linear(in_features, n_actions)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The Q-values of a batch of features.

        Args:
            features: Features ``[batch, in_features]``.

        Returns:
            Q-values ``[batch, n_actions]``.
        """
        return self.linear(features)


def _stream(
    in_features: int, out_features: int, hidden: int | None, linear: LinearFactory
) -> nn.Module:
    if hidden is None:
        return linear(in_features, out_features)
    return nn.Sequential(linear(in_features, hidden), nn.ReLU(), linear(hidden, out_features))


class DuelingHead(nn.Module):
    """Dueling head (Wang et al. 2016): Q = V + (A - mean_a A), or A - max_a A with "max".

    `hidden` adds one ReLU layer of that width to each stream (modules `value` and
    `advantage`). With None both streams are linear and share one layer, `linear`, whose output
    is [V, A_1 .. A_n]; the mean aggregation of that output is a fixed matrix, so the head costs
    one layer and one matmul. ``linear`` builds each layer (``nn.Linear`` or a noisy layer).

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        hidden: The width of a ReLU layer in each stream; None: both streams linear, in one layer.
        aggregator: "mean" (A - mean A) or "max" (A - max A).
        linear: The layer factory ``(in_features, out_features) -> module``; default ``nn.Linear``.

    Raises:
        ValueError: If a size is not a positive int or ``aggregator`` is unknown.
    """

    def __init__(
        self,
        in_features: int,
        n_actions: int,
        hidden: int | None = None,
        aggregator: Aggregator = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        check_positive("in_features", in_features)
        check_positive("n_actions", n_actions)
        if hidden is not None:
            check_positive("hidden", hidden)
        if aggregator not in ("mean", "max"):
            raise ValueError(f"aggregator must be 'mean' or 'max', got {aggregator!r}")
        self.aggregator = aggregator
        self.hidden = hidden
        if hidden is None:
            self.linear = linear(in_features, 1 + n_actions)
        else:
            self.value = _stream(in_features, 1, hidden, linear)
            self.advantage = _stream(in_features, n_actions, hidden, linear)
        # [V, A] @ combine = V + A - mean A: row 0 adds V to every action, rows 1.. centre A.
        combine = torch.cat([torch.ones(1, n_actions), torch.eye(n_actions) - 1.0 / n_actions])
        self.register_buffer("combine", combine, persistent=False)

    def streams(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Return the raw value [B, 1] and advantage [B, n_actions] streams.

        Args:
            features: Features ``[B, in_features]``.
        """
        if self.hidden is None:
            out = self.linear(features)
            return out[:, :1], out[:, 1:]
        return self.value(features), self.advantage(features)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The Q-values V + (A - baseline) of a batch of features.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            Q-values ``[B, n_actions]``.
        """
        if self.aggregator == "mean" and self.hidden is None:
            return self.linear(features) @ self.combine
        value, advantage = self.streams(features)
        if self.aggregator == "mean":
            baseline = advantage.mean(dim=1, keepdim=True)
        else:
            baseline = advantage.amax(dim=1, keepdim=True)
        return value + (advantage - baseline)
