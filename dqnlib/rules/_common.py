"""What the rules of this package share: row selection, weighting, stats, network checks."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from dqnlib.update_rule import RuleOutput, TensorBatch


def rows(distribution: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``distribution[i, action[i]]``: [B, A, N] -> [B, N]."""
    index = action.long().view(-1, 1, 1).expand(-1, 1, distribution.shape[-1])
    return distribution.gather(1, index).squeeze(1)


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


def weighted_mean(per_row: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
    """The batch mean of ``weights * per_row`` (plain mean without weights)."""
    return per_row.mean() if weights is None else (weights * per_row).mean()


def per_row_output(
    per_row: torch.Tensor,
    priorities: torch.Tensor,
    batch: TensorBatch,
    q_all: torch.Tensor | None,
    name: str,
) -> RuleOutput:
    """The ``RuleOutput`` of a rule with a loss per row: the (importance-weighted) batch mean,
    detached priorities, and when ``q_all`` (the expected Q-values, given only when stats are
    asked for) is given, its |Q| stats (what the divergence guard reads) and the loss's mean
    under ``name``."""
    loss = weighted_mean(per_row, batch.weights)
    if q_all is None:
        return RuleOutput(loss, priorities.detach(), {})
    q_abs = q_all.detach().abs()
    stats = {"q_mean_abs": q_abs.mean(), "q_max_abs": q_abs.max(), name: per_row.detach().mean()}
    return RuleOutput(loss, priorities.detach(), stats)


def distribution_of(network: nn.Module, rule: str, head: str) -> Callable[..., torch.Tensor]:
    """``network.distribution``, or a TypeError naming the head the rule needs."""
    try:
        return network.distribution
    except AttributeError:
        raise TypeError(
            f"the {rule} rule needs a network with a distribution (network.head {head!r}, or "
            f"a module with a `distribution` method); {type(network).__name__} has none"
        ) from None
