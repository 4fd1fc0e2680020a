"""The heads of the offline rules: a multi-head ensemble (REM) and a Q-head beside a
behaviour model (discrete BCQ).

Each head's ``forward`` is what acting and evaluation use; ``distribution`` is what its rule
learns from, ``[batch, n_actions, outputs]`` as the distributional heads give it.
"""

from __future__ import annotations

import torch
from torch import nn

from dqnlib.math.offline import bcq_allowed, filtered_q
from dqnlib.networks.distributional import ActionOutputs
from dqnlib.networks.heads import LinearFactory


class MultiHead(nn.Module):
    """``heads`` Q-value estimates per action from one layer over shared features (REM's
    ensemble, Agarwal et al. 2020); ``forward`` is their mean, what REM acts with.

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        heads: The ensemble's size K (>= 1); default 200, REM's.
        dueling: Whether each head is dueling.
        aggregator: The dueling baseline, "mean" or "max".
        linear: The layer factory; default ``nn.Linear``.

    Raises:
        ValueError: If a size is not a positive int or ``aggregator`` is unknown.
    """

    def __init__(
        self,
        in_features: int,
        n_actions: int,
        *,
        heads: int = 200,
        dueling: bool = False,
        aggregator: str = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        self.heads = heads
        self.outputs = ActionOutputs(in_features, n_actions, heads, dueling, aggregator, linear)

    def distribution(self, features: torch.Tensor) -> torch.Tensor:
        """Every head's Q-values.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            ``[B, A, heads]``.
        """
        return self.outputs(features)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The heads' mean Q-values.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            ``[B, A]``.
        """
        return self.distribution(features).mean(-1)


class BCQHead(nn.Module):
    """Discrete BCQ (Fujimoto et al. 2019): Q-values and a behaviour model's logits over
    shared features; ``forward`` gives the Q-values of the actions the model allows
    (``bcq_allowed``: relative probability above ``threshold``) and -inf elsewhere, so the
    greedy action is BCQ's.

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        threshold: tau in [0, 1); default 0.3, the paper's.
        dueling: Whether the Q-values are dueling (the logits never are).
        aggregator: The dueling baseline, "mean" or "max".
        linear: The layer factory of both outputs; default ``nn.Linear``.

    Raises:
        ValueError: If a size is not a positive int, ``threshold`` is not in [0, 1), or
            ``aggregator`` is unknown.
    """

    def __init__(
        self,
        in_features: int,
        n_actions: int,
        *,
        threshold: float = 0.3,
        dueling: bool = False,
        aggregator: str = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        bcq_allowed(torch.zeros(1, 1), threshold)  # checks the threshold
        self.threshold = float(threshold)
        self.q = ActionOutputs(in_features, n_actions, 1, dueling, aggregator, linear)
        self.behaviour = linear(in_features, n_actions)

    def distribution(self, features: torch.Tensor) -> torch.Tensor:
        """The Q-values and the behaviour logits.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            ``[B, A, 2]``: ``[..., 0]`` the Q-values, ``[..., 1]`` the logits.
        """
        return torch.cat([self.q(features), self.behaviour(features).unsqueeze(-1)], dim=-1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The Q-values of the allowed actions, -inf for the others.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            ``[B, A]``.
        """
        q, logits = self.distribution(features).unbind(-1)
        return filtered_q(q, bcq_allowed(logits, self.threshold))
