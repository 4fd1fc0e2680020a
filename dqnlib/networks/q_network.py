"""QNetwork: a torso followed by a head."""

from __future__ import annotations

from typing import ClassVar

import torch
from torch import nn


class QNetwork(nn.Module):
    """Compose a torso and a head: forward(obs) = head(torso(obs)) -> [batch, n_actions].

    The agent only relies on the nn.Module call; any module with that mapping can replace it.
    With a distributional head, ``distribution(obs, *args)`` is the head's distribution of
    the torso's features and ``support`` the categorical head's atoms.

    Args:
        torso: The module from observations to features ``[batch, features]``.
        head: The module from features to Q-values (optionally with ``distribution`` and
            ``support``).
    """

    __jit_unused_properties__: ClassVar[list[str]] = ["support"]  # TorchScript: not compiled

    def __init__(self, torso: nn.Module, head: nn.Module) -> None:
        super().__init__()
        self.torso = torso
        self.head = head

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The Q-values of a batch of observations.

        Args:
            obs: Observations ``[batch, ...]`` (a tensor, or a dict of tensors for a multi-input
                torso).

        Returns:
            Q-values ``[batch, n_actions]`` (``[batch, D, N]`` for a branching head).
        """
        return self.head(self.torso(obs))

    def distribution(self, obs: torch.Tensor, *args: torch.Tensor) -> torch.Tensor:
        """The head's distribution (``[batch, n_actions, n_atoms]``) of ``obs``'s features.

        Args:
            obs: Observations ``[batch, ...]``.
            *args: Passed on to the head (IQN's fractions ``taus`` ``[batch, N]``).

        Returns:
            The head's distribution, atoms last.
        """
        return self.head.distribution(self.torso(obs), *args)

    @property
    def support(self) -> torch.Tensor:
        """The categorical head's atoms."""
        return self.head.support
