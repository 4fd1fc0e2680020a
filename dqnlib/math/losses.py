"""TD losses: (q_taken, target, weights) -> (scalar loss, detached td_error = target - q_taken).

The loss is the batch mean of weights * elementwise loss (weights = importance weights, or all
ones when None). The target is detached: gradients flow only through q_taken.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F

LossFn = Callable[..., tuple[torch.Tensor, torch.Tensor]]
"""A TD loss: ``(q_taken, target, weights) -> (scalar loss, detached td_error)``."""


def _check(q_taken: torch.Tensor, target: torch.Tensor, weights: torch.Tensor | None) -> None:
    if q_taken.dim() != 1 or target.shape != q_taken.shape:
        raise ValueError(
            f"q_taken and target must both have shape [batch], "
            f"got q_taken {tuple(q_taken.shape)} and target {tuple(target.shape)}"
        )
    if weights is not None and weights.shape != q_taken.shape:
        raise ValueError(
            f"weights must have shape {tuple(q_taken.shape)}, got {tuple(weights.shape)}"
        )


def huber_loss(
    q_taken: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor | None = None,
    delta: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Huber loss: 0.5 x^2 for |x| <= delta, else delta * (|x| - 0.5 delta), x = target - q.

    Args:
        q_taken: The online Q-values of the taken actions, ``[batch]``.
        target: The TD targets, ``[batch]`` (detached here).
        weights: Importance weights ``[batch]``; None: all ones.
        delta: Where the loss turns from quadratic to linear (> 0).

    Returns:
        The weighted batch-mean loss (a scalar) and the detached TD error target - q_taken,
            ``[batch]``.

    Raises:
        ValueError: If ``delta`` <= 0 or the shapes do not match.
    """
    if not delta > 0:
        raise ValueError(f"delta must be > 0, got {delta!r}")
    _check(q_taken, target, weights)
    target = target.detach()
    td_error = target - q_taken.detach()
    if weights is None:  # torch's own mean: one op and one backward node fewer
        return F.huber_loss(q_taken, target, delta=delta), td_error
    elementwise = F.huber_loss(q_taken, target, reduction="none", delta=delta)
    return (weights * elementwise).mean(), td_error


def mse_loss(
    q_taken: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor | None = None,
    delta: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Squared error x^2, x = target - q. `delta` is unused (same signature as huber_loss).

    Args:
        q_taken: The online Q-values of the taken actions, ``[batch]``.
        target: The TD targets, ``[batch]`` (detached here).
        weights: Importance weights ``[batch]``; None: all ones.
        delta: Unused.

    Returns:
        The weighted batch-mean loss (a scalar) and the detached TD error target - q_taken,
            ``[batch]``.

    Raises:
        ValueError: If the shapes do not match.
    """
    _check(q_taken, target, weights)
    target = target.detach()
    td_error = target - q_taken.detach()
    if weights is None:
        return F.mse_loss(q_taken, target), td_error
    return (weights * (target - q_taken).square()).mean(), td_error
