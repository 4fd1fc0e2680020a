"""Munchausen RL (Vieillard et al. 2020): the scaled log-policy bonus and the soft next value.

pi = softmax(q / temperature) of the target network. The target adds
``alpha * clip(temperature * log pi(a|s), l0, 0)`` to the reward and bootstraps from the soft
value ``sum_a' pi(a'|s') (q(s', a') - temperature * log pi(a'|s'))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dqnlib.update_rule import masked, taken


@dataclass(frozen=True)
class Munchausen:
    """M-DQN's constants: ``alpha`` (bonus scale), ``temperature`` (entropy), ``l0`` (clip).

    Defaults are the paper's (alpha 0.9, temperature 0.03, l0 -1)."""

    alpha: float = 0.9
    temperature: float = 0.03
    l0: float = -1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.alpha) and 0 <= self.alpha <= 1):
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha!r}")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ValueError(f"temperature must be > 0, got {self.temperature!r}")
        if not (math.isfinite(self.l0) and self.l0 < 0):
            raise ValueError(f"l0 must be a finite number < 0, got {self.l0!r}")

    def log_policy(self, q: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """log softmax(q / temperature) over actions (-inf where ``mask`` is False)."""
        return torch.log_softmax(masked(q, mask) / self.temperature, dim=1)

    def bonus(self, q_target_obs: torch.Tensor, action: torch.Tensor,
              mask: torch.Tensor | None = None) -> torch.Tensor:  # fmt: skip
        """``alpha * clip(temperature * log pi(a|s), l0, 0)`` per row: ``[batch]``."""
        log_pi = taken(self.log_policy(q_target_obs, mask), action)
        return self.alpha * (self.temperature * log_pi).clamp(self.l0, 0.0)

    def next_weights(
        self, q_target_next: torch.Tensor, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """pi(a'|s') and the entropy term ``temperature * log pi(a'|s')`` (0 where masked)."""
        log_pi = self.log_policy(q_target_next, mask)
        allowed = torch.isfinite(log_pi)
        zero = torch.zeros_like(log_pi)
        return log_pi.exp(), torch.where(allowed, self.temperature * log_pi, zero)

    def target(
        self,
        reward: torch.Tensor,
        discount: torch.Tensor,
        action: torch.Tensor,
        q_target_obs: torch.Tensor,
        q_target_next: torch.Tensor,
        next_mask: torch.Tensor | None = None,
        mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The M-DQN target per row: r + bonus + discount * soft value of s'."""
        pi, entropy = self.next_weights(q_target_next, next_mask)
        q_next = torch.where(pi > 0, q_target_next, torch.zeros_like(q_target_next))
        soft_value = (pi * (q_next - entropy)).sum(1)
        return reward + self.bonus(q_target_obs, action, mask) + discount * soft_value
