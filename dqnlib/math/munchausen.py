"""Munchausen RL (Vieillard et al. 2020): the scaled log-policy bonus and the soft next value.

pi = softmax(q / temperature) of the target network. The target adds
``alpha * clip(temperature * log pi(a|s), l0, 0)`` to the reward and bootstraps from the soft
value ``sum_a' pi(a'|s') (q(s', a') - temperature * log pi(a'|s'))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dqnlib.math.actions import masked, taken


@dataclass(frozen=True)
class Munchausen:
    """M-DQN's constants: ``alpha`` (bonus scale), ``temperature`` (entropy), ``l0`` (clip).

    Defaults are the paper's (alpha 0.9, temperature 0.03, l0 -1).

    Args:
        alpha: The bonus scale, in [0, 1] (0: soft DQN without the bonus).
        temperature: The entropy temperature (> 0).
        l0: The lower clip of the scaled log-policy (< 0).

    Raises:
        ValueError: If a constant is out of range.
    """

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
        """log softmax(q / temperature) over actions (-inf where ``mask`` is False).

        Args:
            q: Q-values ``[batch, n_actions]``.
            mask: ``[batch, n_actions]`` bool, True = allowed; None: all allowed.

        Returns:
            log pi, ``[batch, n_actions]``.
        """
        return torch.log_softmax(masked(q, mask) / self.temperature, dim=1)

    def bonus(
        self, q_target_obs: torch.Tensor, action: torch.Tensor, mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``alpha * clip(temperature * log pi(a|s), l0, 0)`` per row: ``[batch]``.

        Args:
            q_target_obs: The target network's Q-values of ``obs``, ``[batch, n_actions]``.
            action: The actions taken, ``[batch]``.
            mask: Allowed actions in ``obs``; None: all allowed.

        Returns:
            The bonus, ``[batch]``.
        """
        log_pi = taken(self.log_policy(q_target_obs, mask), action)
        return self.alpha * (self.temperature * log_pi).clamp(self.l0, 0.0)

    def next_weights(
        self, q_target_next: torch.Tensor, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """pi(a'|s') and the entropy term ``temperature * log pi(a'|s')`` (0 where masked).

        Args:
            q_target_next: The target network's Q-values of ``next_obs``, ``[batch, n_actions]``.
            mask: Allowed actions in ``next_obs``; None: all allowed.

        Returns:
            pi and the entropy term, each ``[batch, n_actions]``.
        """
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
        """The M-DQN target per row: r + bonus + discount * soft value of s'.

        Args:
            reward: Rewards ``[batch]``.
            discount: gamma^n * (1 - terminated), ``[batch]``.
            action: The actions taken, ``[batch]``.
            q_target_obs: The target network's Q-values of ``obs``, ``[batch, n_actions]``.
            q_target_next: The target network's Q-values of ``next_obs``, ``[batch, n_actions]``.
            next_mask: Allowed actions in ``next_obs``; None: all allowed.
            mask: Allowed actions in ``obs``; None: all allowed.

        Returns:
            The targets, ``[batch]``.
        """
        pi, entropy = self.next_weights(q_target_next, next_mask)
        q_next = torch.where(pi > 0, q_target_next, torch.zeros_like(q_target_next))
        soft_value = (pi * (q_next - entropy)).sum(1)
        return reward + self.bonus(q_target_obs, action, mask) + discount * soft_value
