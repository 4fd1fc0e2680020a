"""The update-rule seam: a rule sees the networks and the whole batch and returns a loss.

The agent keeps what every rule shares (optimizer step, clipping, target sync, counters); a rule
decides what the loss is. ``TDRule`` is the DQN / Double DQN rule built from the pure target and
loss functions of ``dqnlib.targets`` and ``dqnlib.losses``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch
from torch import nn

from dqnlib.losses import LossFn, huber_loss
from dqnlib.spaces import Observation
from dqnlib.targets import DoubleDQNTarget, TargetRule


@dataclass(slots=True)
class TensorBatch:
    """A batch as tensors on the learner's device; every tensor has leading dim batch.

    ``discount`` is gamma^m * (1 - terminated); ``weights`` are importance weights or None
    when every row weighs the same (uniform sampling). ``indices`` and ``partition`` stay on
    the host (replay slots and the part each row came from, 0 = main). ``action_mask`` and
    ``next_action_mask`` ([batch, n_actions] bool, True = allowed) are optional fields a rule
    should honour when present. ``obs``/``next_obs`` are one tensor, or a dict of tensors by
    entry name for Dict/Tuple observation spaces (``dqnlib.spaces``): rules pass them to the
    networks as they are.

    Args:
        obs: Observations ``[batch, ...]``: a tensor, or a dict of tensors by entry name.
        action: Actions taken, ``[batch]`` (``[batch, branches]`` for MultiDiscrete actions).
        reward: The n-step discounted reward sums, ``[batch]``.
        discount: gamma^m * (1 - terminated), ``[batch]``.
        next_obs: The observations m steps later, shaped as ``obs``.
        weights: Importance weights ``[batch]``; None: every row weighs the same.
        indices: The rows' replay slots (host array), for ``update_priorities``; None when not from
            a replay.
        partition: The part each row came from (host array, 0 = main); None for a replay of one
            part.
        action_mask: ``[batch, n_actions]`` bool, True = allowed in ``obs``; None: all allowed.
        next_action_mask: The same for ``next_obs``; None: all allowed.
        extras: Further per-row tensors by name for rules that need them (the rollout learner's
            ``returns``); default empty.
    """

    obs: Observation
    action: torch.Tensor
    reward: torch.Tensor
    discount: torch.Tensor
    next_obs: Observation
    weights: torch.Tensor | None = None
    indices: np.ndarray | None = None
    partition: np.ndarray | None = None
    action_mask: torch.Tensor | None = None
    next_action_mask: torch.Tensor | None = None
    extras: dict[str, torch.Tensor] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.reward)


class RuleOutput(NamedTuple):
    """What one rule call returns.

    ``loss``: the scalar to minimise. ``priorities``: per-row tensor whose absolute value
    becomes each row's new replay priority (e.g. the TD error), or None. ``stats``: detached
    scalar tensors (only when asked for; read on the host at the logging interval).

    Attributes:
        loss: The scalar loss to minimise.
        priorities: ``[batch]`` tensor whose absolute value becomes each row's new priority, or
            None.
        stats: Detached scalar tensors by name (empty unless asked for with ``with_stats``).
    """

    loss: torch.Tensor
    priorities: torch.Tensor | None
    stats: Mapping[str, torch.Tensor]


@runtime_checkable
class UpdateRule(Protocol):
    """``rule(online, target, batch, with_stats) -> RuleOutput``.

    ``uses_target``: whether the agent keeps a target network (False: ``target`` is None, as
    in PQN). ``priorities(online, target, batch)``: per-row priorities without gradients, for
    an actor that prioritises its own transitions (Ape-X). A rule with random parts draws from
    torch's generator, which the agent saves in its checkpoints.
    """

    uses_target: bool

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput: ...

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row priorities of ``batch`` without gradients (an actor's own transitions).

        Args:
            online: The online network.
            target: The target network, or None for a rule with ``uses_target = False``.
            batch: The rows to score.

        Returns:
            ``[batch]`` tensor of priorities (its absolute value is used), computed without
                gradients.
        """
        ...


def masked(q_values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """``q_values`` with disallowed actions (mask False) at -inf; unchanged when mask is None.

    A row with no allowed action (a state where the episode ends) is left as it is, so that
    its bootstrap stays finite (its discount is 0 when the transition is terminal).

    Args:
        q_values: Q-values ``[batch, n_actions]``.
        mask: ``[batch, n_actions]`` bool, True = allowed; None: all allowed.

    Returns:
        The masked Q-values, same shape.
    """
    if mask is None:
        return q_values
    mask = mask | ~mask.any(dim=1, keepdim=True)
    return q_values.masked_fill(~mask, float("-inf"))


def taken(q_values: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Q of the taken action per row: ``q_values[i, action[i]]``, shape [batch]; for
    branching Q-values ``[batch, D, N]`` and actions ``[batch, D]``, per branch ``[batch, D]``.

    Args:
        q_values: Q-values ``[batch, n_actions]`` (or ``[batch, D, N]``).
        action: Action indices ``[batch]`` (or ``[batch, D]``).

    Returns:
        The Q-values of the taken actions, ``[batch]`` (or ``[batch, D]``).
    """
    return q_values.gather(-1, action.long().unsqueeze(-1)).squeeze(-1)


def td_stats(q_all: torch.Tensor, td_error: torch.Tensor) -> dict[str, torch.Tensor]:
    """A TD rule's stats: mean and max |Q| of the online Q-values (the divergence guard reads
    ``q_max_abs``) and the mean |TD error|, detached.

    Args:
        q_all: The online Q-values of the batch, any shape.
        td_error: The per-row TD errors.

    Returns:
        Detached 0-dim tensors ``q_mean_abs``, ``q_max_abs`` and ``td_error_mean_abs``.
    """
    q_abs = q_all.detach().abs()
    return {
        "q_mean_abs": q_abs.mean(),
        "q_max_abs": q_abs.max(),
        "td_error_mean_abs": td_error.detach().abs().mean(),
    }


class TDRule:
    """One-step (or n-step) TD learning: ``loss(Q(s, a), target(r, discount, Q'(s')))``.

    ``target`` is a ``TargetRule`` (``DQNTarget``, ``DoubleDQNTarget``, or any object with the
    same call) and ``loss`` a TD loss ``(q_taken, target, weights) -> (loss, td_error)``.
    Disallowed next actions (``batch.next_action_mask``) are never bootstrapped from.

    Branching Q-values ``[batch, D, N]`` (MultiDiscrete actions, Tavakoli et al. 2018): the
    target rule runs per branch and the target is their mean, y = r + discount * (1/D)
    sum_d Q'_d(s', a'_d) (a'_d chosen by the rule: the online argmax for Double); the loss is
    the mean over branches of loss(Q_d(s, a_d), y), the priority the mean |TD error|.

    ``fuse_online``: a rule that needs the online network on ``next_obs`` too (Double DQN)
    runs it once on ``obs`` and ``next_obs`` stacked, instead of twice; the loss and the
    gradients equal the unfused ones within float rounding. One call fewer, but the backward
    pass then runs over both halves: measured slower on the CartPole 4-256-256 network (the
    matmuls dominate) and 3 % faster on a 4-64-64 one, so it is off by default. A network
    whose output depends on the whole batch (BatchNorm) sees both halves together.

    Args:
        target: The target rule; None: ``DoubleDQNTarget()``.
        loss: The TD loss ``(q_taken, target, weights) -> (loss, td_error)``; default ``huber_loss``
            (delta 1).
        fuse_online: Whether to run the online network once on ``obs`` and ``next_obs`` stacked
            (only for a target rule with ``needs_online_next``).

    Raises:
        TypeError: If ``target`` or ``loss`` is not callable.
    """

    uses_target = True

    def __init__(
        self,
        target: TargetRule | None = None,
        loss: LossFn = huber_loss,
        fuse_online: bool = False,
    ) -> None:
        self.target = target or DoubleDQNTarget()
        self.loss = loss
        self.fuse_online = bool(fuse_online)
        if not callable(self.target) or not callable(self.loss):
            raise TypeError("target and loss must be callable")

    def bootstrap(
        self,
        online: nn.Module,
        target: nn.Module,
        batch: TensorBatch,
        q_next_online: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The detached TD target of every row (``q_next_online``: the online network's
        Q-values of ``next_obs`` when the caller has them already).

        Args:
            online: The online network (run on ``next_obs`` only when the target rule needs it).
            target: The target network.
            batch: The batch.
            q_next_online: The online network's Q-values of ``next_obs``, if already computed; None:
                computed here when needed.

        Returns:
            The TD targets, ``[batch]`` (for branching Q-values, the mean over branches).
        """
        with torch.no_grad():
            mask = batch.next_action_mask
            q_next_target = masked(target(batch.next_obs), mask)
            if self.target.needs_online_next:
                if q_next_online is None:
                    q_next_online = online(batch.next_obs)
                q_next_online = masked(q_next_online, mask)
            else:
                q_next_online = None
            if q_next_target.dim() == 3:
                return self._branch_mean_target(batch, q_next_target, q_next_online)
            return self.target(batch.reward, batch.discount, q_next_target, q_next_online)

    def _branch_mean_target(
        self, batch: TensorBatch, q_next_target: torch.Tensor, q_next_online: torch.Tensor | None
    ) -> torch.Tensor:
        rows, branches, width = q_next_target.shape
        y = self.target(
            batch.reward.repeat_interleave(branches),
            batch.discount.repeat_interleave(branches),
            q_next_target.reshape(rows * branches, width),
            None if q_next_online is None else q_next_online.reshape(rows * branches, width),
        )
        return y.view(rows, branches).mean(dim=1)

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        if target is None:
            raise ValueError("TDRule needs a target network (uses_target is True)")
        if self.fuse_online and self.target.needs_online_next:
            rows = len(batch)
            both = online(_stacked(batch.obs, batch.next_obs))
            q_all = both[:rows]
            y = self.bootstrap(online, target, batch, both[rows:].detach())
        else:
            y = self.bootstrap(online, target, batch)
            q_all = online(batch.obs)
        if q_all.dim() == 3:
            return self._branch_loss(q_all, y, batch, with_stats)
        loss, td_error = self.loss(taken(q_all, batch.action), y, batch.weights)
        return RuleOutput(loss, td_error, td_stats(q_all, td_error) if with_stats else {})

    def _branch_loss(
        self, q_all: torch.Tensor, y: torch.Tensor, batch: TensorBatch, with_stats: bool
    ) -> RuleOutput:
        rows, branches, _ = q_all.shape
        q_taken = taken(q_all, batch.action).reshape(rows * branches)
        weights = None if batch.weights is None else batch.weights.repeat_interleave(branches)
        loss, td_error = self.loss(q_taken, y.repeat_interleave(branches), weights)
        td_error = td_error.view(rows, branches).abs().mean(dim=1)
        if not with_stats:
            return RuleOutput(loss, td_error, {})
        real = q_all[torch.isfinite(q_all)]  # without the padding of short branches
        return RuleOutput(loss, td_error, td_stats(real, td_error))

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row |TD error| of ``batch``, without gradients (branching: the mean over branches).

        Args:
            online: The online network.
            target: The target network.
            batch: The rows to score.

        Returns:
            ``[batch]`` tensor of |TD errors|.

        Raises:
            ValueError: If ``target`` is None.
        """
        if target is None:
            raise ValueError("TDRule needs a target network (uses_target is True)")
        with torch.no_grad():
            y = self.bootstrap(online, target, batch)
            q_taken = taken(online(batch.obs), batch.action)
            if q_taken.dim() == 2:  # branching: the mean over branches
                return (y.unsqueeze(1) - q_taken).abs().mean(dim=1)
            return (y - q_taken).abs()

    def __repr__(self) -> str:
        fused = ", fuse_online=True" if self.fuse_online else ""
        return f"TDRule(target={self.target!r}, loss={self.loss!r}{fused})"


def _stacked(obs: Observation, next_obs: Observation) -> Observation:
    """``obs`` then ``next_obs`` along the batch dim (entry by entry for dict observations)."""
    if isinstance(obs, Mapping):
        return {name: torch.cat([obs[name], next_obs[name]]) for name in obs}
    return torch.cat([obs, next_obs])
