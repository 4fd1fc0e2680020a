"""QNetwork: a torso followed by a head."""

from __future__ import annotations

import torch
from torch import nn


class QNetwork(nn.Module):
    """Compose a torso and a head: forward(obs) = head(torso(obs)) -> [batch, n_actions].

    The agent only relies on the nn.Module call; any module with that mapping can replace it.
    """

    def __init__(self, torso: nn.Module, head: nn.Module) -> None:
        super().__init__()
        self.torso = torso
        self.head = head

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.torso(obs))
