"""The TD rule: DQN and Double DQN (and any target rule of the same call), for one action or
per branch of a MultiDiscrete action."""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

from dqnlib.math.actions import masked, taken
from dqnlib.math.losses import LossFn, huber_loss
from dqnlib.math.targets import DoubleDQNTarget, TargetRule
from dqnlib.rules._common import td_stats
from dqnlib.spaces import Observation
from dqnlib.update_rule import RuleOutput, TensorBatch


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
    pass then runs over both halves, so whether it pays depends on the network's shape; off by
    default. A network whose output depends on the whole batch (BatchNorm) sees both halves
    together.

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
    branching = True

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
