"""Discrete CQL (Kumar et al. 2020): a TD or quantile rule's loss plus ``alpha`` times the
logsumexp penalty on the online Q-values (``dqnlib.math.offline.cql_penalty``)."""

from __future__ import annotations

import torch
from torch import nn

from dqnlib.math.actions import taken
from dqnlib.math.distributions import midpoint_fractions, quantile_huber_loss
from dqnlib.math.losses import LossFn, huber_loss
from dqnlib.math.offline import cql_penalty
from dqnlib.math.targets import TargetRule
from dqnlib.rules._common import distribution_of, rows, td_stats, weighted_mean
from dqnlib.rules.quantile import QuantileRule
from dqnlib.rules.td import TDRule
from dqnlib.update_rule import RuleOutput, TensorBatch


def _check_alpha(alpha: float) -> float:
    if not alpha >= 0:
        raise ValueError(f"alpha must be >= 0, got {alpha!r}")
    return float(alpha)


class CQLRule:
    """CQL on DQN: ``loss(Q(s, a), y) + alpha * mean(logsumexp_a' Q(s, a') - Q(s, a))``, y the
    TD rule's target (Double DQN's by default), one online forward for both terms. The
    penalty is importance-weighted as the TD loss is; priorities are the |TD error|.
    Branching Q-values (MultiDiscrete actions): the TD rule's branching loss (each branch's
    Q against the branches' mean target) plus the penalty of every branch, summed.

    Args:
        alpha: The penalty's weight (>= 0; 0 is the TD rule itself); default 1.0, as d3rlpy's
            DiscreteCQL and the paper's Atari runs.
        target: The TD target rule; None: ``DoubleDQNTarget()``.
        loss: The TD loss; default ``huber_loss``.

    Raises:
        ValueError: If ``alpha`` < 0.
    """

    uses_target = True
    branching = True

    def __init__(
        self, alpha: float = 1.0, target: TargetRule | None = None, loss: LossFn = huber_loss
    ) -> None:
        self.alpha = _check_alpha(alpha)
        self.td = TDRule(target, loss)

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        if target is None:
            raise ValueError("CQLRule needs a target network (uses_target is True)")
        y = self.td.bootstrap(online, target, batch)
        q_all = online(batch.obs)
        if q_all.dim() == 3:
            td_loss, td_error = self._branch_td(q_all, y, batch)
        else:
            td_loss, td_error = self.td.loss(taken(q_all, batch.action), y, batch.weights)
        penalty = cql_penalty(q_all, batch.action)
        loss = td_loss + self.alpha * weighted_mean(penalty, batch.weights)
        if not with_stats:
            return RuleOutput(loss, td_error, {})
        real = q_all[torch.isfinite(q_all)]  # without the padding of short branches
        stats = {**td_stats(real, td_error), "cql_penalty": penalty.detach().mean()}
        return RuleOutput(loss, td_error, stats)

    def _branch_td(
        self, q_all: torch.Tensor, y: torch.Tensor, batch: TensorBatch
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Each branch's ``loss(Q_d(s, a_d), y)``; the per-row mean |TD error| over branches."""
        rows, branches, _ = q_all.shape
        q_taken = taken(q_all, batch.action).reshape(rows * branches)
        weights = None if batch.weights is None else batch.weights.repeat_interleave(branches)
        loss, td_error = self.td.loss(q_taken, y.repeat_interleave(branches), weights)
        return loss, td_error.view(rows, branches).abs().mean(dim=1)

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row |TD error| without gradients (the penalty plays no part).

        Args:
            online: The online network.
            target: The target network.
            batch: The rows to score.

        Returns:
            ``[batch]`` |TD errors|.
        """
        return self.td.priorities(online, target, batch)

    def __repr__(self) -> str:
        return f"CQLRule(alpha={self.alpha}, target={self.td.target!r}, loss={self.td.loss!r})"


class QuantileCQLRule:
    """CQL on QR-DQN, the paper's Atari form: the quantile Huber loss plus ``alpha`` times
    the logsumexp penalty on the expected Q-values (the quantiles' mean). Priorities are the
    per-row quantile loss.

    Args:
        alpha: The penalty's weight (>= 0); default 1.0.
        kappa: The Huber threshold of the quantile loss (>= 0).
        double: Whether the online network picks a* (Double DQN).

    Raises:
        ValueError: If ``alpha`` or ``kappa`` < 0.
    """

    uses_target = True

    def __init__(self, alpha: float = 1.0, kappa: float = 1.0, double: bool = True) -> None:
        self.alpha = _check_alpha(alpha)
        self.quantile = QuantileRule(kappa, double)

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        if target is None:
            raise ValueError("QuantileCQLRule needs a target network (uses_target is True)")
        wanted = self.quantile.target(online, target, batch)
        values = distribution_of(online, "quantile_cql", "quantile")(batch.obs)
        fractions = midpoint_fractions(values.shape[-1], values.device)
        per_row = quantile_huber_loss(
            rows(values, batch.action), wanted, fractions, self.quantile.kappa
        )
        q_all = values.mean(-1)
        penalty = cql_penalty(q_all, batch.action)
        loss = weighted_mean(per_row + self.alpha * penalty, batch.weights)
        if not with_stats:
            return RuleOutput(loss, per_row.detach(), {})
        q_abs = q_all.detach().abs()
        stats = {
            "q_mean_abs": q_abs.mean(),
            "q_max_abs": q_abs.max(),
            "quantile_loss": per_row.detach().mean(),
            "cql_penalty": penalty.detach().mean(),
        }
        return RuleOutput(loss, per_row.detach(), stats)

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row quantile loss without gradients.

        Args:
            online: The online network.
            target: The target network.
            batch: The rows to score.

        Returns:
            ``[batch]`` losses.
        """
        return self.quantile.priorities(online, target, batch)

    def __repr__(self) -> str:
        return f"QuantileCQLRule(alpha={self.alpha}, kappa={self.quantile.kappa})"
