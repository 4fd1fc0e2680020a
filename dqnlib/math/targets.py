"""Bootstrapped TD targets as pure tensor functions, and target-rule objects for the agent.

`discount` is gamma^n * (1 - terminated) per transition, as produced by replay. The functions
do not detach; call them under torch.no_grad() (the agent does).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch


def _check(reward: torch.Tensor, discount: torch.Tensor, q_next: torch.Tensor, name: str) -> None:
    if q_next.dim() != 2:
        raise ValueError(f"{name} must have shape [batch, n_actions], got {tuple(q_next.shape)}")
    batch = q_next.shape[:1]
    if reward.shape != batch or discount.shape != batch:
        raise ValueError(
            f"reward and discount must have shape [{batch[0]}] to match {name}, "
            f"got reward {tuple(reward.shape)} and discount {tuple(discount.shape)}"
        )


def dqn_target(
    reward: torch.Tensor, discount: torch.Tensor, q_next_target: torch.Tensor
) -> torch.Tensor:
    """Return reward + discount * max_a q_next_target[:, a], shape [batch].

    Args:
        reward: Rewards ``[batch]``.
        discount: gamma^n * (1 - terminated), ``[batch]``.
        q_next_target: The target network's Q-values of the next observations, ``[batch,
            n_actions]``.

    Returns:
        The targets, ``[batch]``.

    Raises:
        ValueError: If the shapes do not match.
    """
    _check(reward, discount, q_next_target, "q_next_target")
    return reward + discount * q_next_target.amax(dim=1)


def double_dqn_target(
    reward: torch.Tensor,
    discount: torch.Tensor,
    q_next_target: torch.Tensor,
    q_next_online: torch.Tensor,
) -> torch.Tensor:
    """Return reward + discount * q_next_target[:, argmax_a q_next_online] (van Hasselt 2016).

    Args:
        reward: Rewards ``[batch]``.
        discount: gamma^n * (1 - terminated), ``[batch]``.
        q_next_target: The target network's Q-values of the next observations, ``[batch,
            n_actions]``.
        q_next_online: The online network's Q-values of the same, same shape (they pick the action).

    Returns:
        The targets, ``[batch]``.

    Raises:
        ValueError: If the shapes do not match.
    """
    _check(reward, discount, q_next_target, "q_next_target")
    if q_next_online.shape != q_next_target.shape:
        raise ValueError(
            f"q_next_online shape {tuple(q_next_online.shape)} must equal "
            f"q_next_target shape {tuple(q_next_target.shape)}"
        )
    best = q_next_online.argmax(dim=1, keepdim=True)
    return reward + discount * q_next_target.gather(1, best).squeeze(1)


@runtime_checkable
class TargetRule(Protocol):
    """What the agent needs from a target rule.

    `needs_online_next` tells the agent whether to compute the online net on next_obs;
    when False it passes q_next_online=None.
    """

    needs_online_next: bool

    def __call__(
        self,
        reward: torch.Tensor,
        discount: torch.Tensor,
        q_next_target: torch.Tensor,
        q_next_online: torch.Tensor | None,
    ) -> torch.Tensor: ...


class DQNTarget:
    """The DQN rule (Mnih et al. 2015): bootstrap from the target net's max."""

    needs_online_next = False

    def __call__(
        self,
        reward: torch.Tensor,
        discount: torch.Tensor,
        q_next_target: torch.Tensor,
        q_next_online: torch.Tensor | None = None,
    ) -> torch.Tensor:
        return dqn_target(reward, discount, q_next_target)

    def __repr__(self) -> str:
        return "DQNTarget()"


class DoubleDQNTarget:
    """The Double DQN rule: the online net selects the action, the target net evaluates it."""

    needs_online_next = True

    def __call__(
        self,
        reward: torch.Tensor,
        discount: torch.Tensor,
        q_next_target: torch.Tensor,
        q_next_online: torch.Tensor | None,
    ) -> torch.Tensor:
        if q_next_online is None:
            raise ValueError("q_next_online is required by DoubleDQNTarget")
        return double_dqn_target(reward, discount, q_next_target, q_next_online)

    def __repr__(self) -> str:
        return "DoubleDQNTarget()"


@dataclass(frozen=True)
class FunctionTarget:
    """Adapt a plain function fn(reward, discount, q_next_target, q_next_online) to TargetRule.

    Args:
        fn: The function ``fn(reward, discount, q_next_target, q_next_online) -> targets [batch]``.
        needs_online_next: Whether ``fn`` needs ``q_next_online`` (False: it gets None).
    """

    fn: Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None], torch.Tensor]
    needs_online_next: bool = False

    def __call__(
        self,
        reward: torch.Tensor,
        discount: torch.Tensor,
        q_next_target: torch.Tensor,
        q_next_online: torch.Tensor | None,
    ) -> torch.Tensor:
        return self.fn(reward, discount, q_next_target, q_next_online)
