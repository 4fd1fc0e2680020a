"""Distributional targets and losses as pure tensor functions (C51, QR-DQN, IQN).

Distributions are atoms last: ``[batch, n_atoms]`` for one action per row. ``discount`` is
gamma^n * (1 - terminated) per row, as replay stores it. Call the targets under
``torch.no_grad()``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def midpoint_fractions(n: int, device: torch.device | None = None) -> torch.Tensor:
    """The fractions ``(2i + 1) / 2n`` for i = 0..n-1 (QR-DQN's quantile midpoints).

    Args:
        n: The number of fractions.
        device: Where to create them; None: the default device.

    Returns:
        float32 fractions ``[n]``.
    """
    return (torch.arange(n, device=device, dtype=torch.float32) + 0.5) / n


def categorical_projection(
    support: torch.Tensor, probs: torch.Tensor, reward: torch.Tensor, discount: torch.Tensor
) -> torch.Tensor:
    """C51's projection (Bellemare et al. 2017) of the distribution of ``r + discount * z``
    onto ``support`` (evenly spaced atoms z_j): ``[batch, n_atoms]``.

    Each shifted atom, clipped to [v_min, v_max], splits its mass between the two atoms
    around it in proportion to closeness: m_j = sum_i p_i * max(0, 1 - |Tz_i - z_j| / dz),
    computed by scattering each atom's mass to its two neighbours (O(batch * n_atoms)).
    A terminal row (discount 0) puts all mass at the atoms around r.

    Args:
        support: The atoms z, ``[n_atoms]``, evenly spaced and increasing.
        probs: The next-state probabilities over ``support``, ``[batch, n_atoms]``.
        reward: Rewards ``[batch]``.
        discount: gamma^n * (1 - terminated), ``[batch]``.

    Returns:
        The projected probabilities, ``[batch, n_atoms]``.

    Raises:
        ValueError: If ``probs`` is not ``[batch, n_atoms]``.
    """
    if probs.dim() != 2 or probs.shape[1] != support.shape[0]:
        raise ValueError(
            f"probs must be [batch, {support.shape[0]}] (one row per transition over the "
            f"support), got {list(probs.shape)}"
        )
    last = support.shape[0] - 1
    v_min, v_max = support[0], support[-1]
    shifted = (reward[:, None] + discount[:, None] * support[None, :]).clamp(v_min, v_max)
    position = ((shifted - v_min) * (last / (v_max - v_min))).clamp(0, last)  # in atoms
    lower = position.floor()
    upper_share = position - lower  # the mass past the lower atom goes to the next one
    lower = lower.long()
    upper = (lower + 1).clamp(max=last)  # on v_max: upper_share is 0
    projected = torch.zeros_like(probs)
    projected.scatter_add_(1, lower, probs * (1.0 - upper_share))
    return projected.scatter_add_(1, upper, probs * upper_share)


def quantile_huber_loss(
    predicted: torch.Tensor,
    target: torch.Tensor,
    fractions: torch.Tensor,
    kappa: float = 1.0,
) -> torch.Tensor:
    """Per-row quantile Huber loss (Dabney et al. 2018): ``[batch]``.

    ``predicted`` [B, N] are values at ``fractions`` tau [B, N] (or [N]); ``target`` [B, M]
    are target samples (detached here). With u_ij = target_j - predicted_i:
    rho(u) = |tau_i - 1{u < 0}| * L(u), L the Huber loss with threshold kappa divided by
    kappa (kappa = 0: L(u) = |u|, plain quantile regression). Summed over i, averaged over j.

    Args:
        predicted: The predicted values at ``fractions``, ``[B, N]``.
        target: The target samples, ``[B, M]`` (detached here).
        fractions: The fractions tau of ``predicted``, ``[B, N]`` or ``[N]``.
        kappa: The Huber threshold (>= 0; 0: plain quantile regression).

    Returns:
        The per-row loss, ``[B]``.

    Raises:
        ValueError: If ``kappa`` < 0 or the shapes do not match.
    """
    if not kappa >= 0:
        raise ValueError(f"kappa must be >= 0, got {kappa!r}")
    if predicted.dim() != 2 or target.dim() != 2 or target.shape[0] != predicted.shape[0]:
        raise ValueError(
            f"predicted and target must be [batch, N] and [batch, M], got "
            f"{list(predicted.shape)} and {list(target.shape)}"
        )
    target = target.detach()
    pred, wanted = torch.broadcast_tensors(predicted[:, :, None], target[:, None, :])  # [B, N, M]
    tau = (fractions if fractions.dim() == 2 else fractions.expand_as(predicted))[:, :, None]
    with torch.no_grad():  # |tau - 1{u < 0}|, with 1 / kappa folded in
        weight = torch.where(wanted < pred, 1.0 - tau, tau)
        if kappa > 0:
            weight = weight / kappa
    if kappa == 0:
        elementwise = (wanted - pred).abs()
    else:  # torch's fused Huber: one kernel forward and backward
        elementwise = F.huber_loss(pred, wanted, reduction="none", delta=kappa)
    return (weight * elementwise).mean(2).sum(1)


def quantile_target(
    reward: torch.Tensor, discount: torch.Tensor, next_values: torch.Tensor
) -> torch.Tensor:
    """The target samples ``r + discount * theta_j(s', a*)``: ``[batch, M]``.

    Args:
        reward: Rewards ``[batch]``.
        discount: gamma^n * (1 - terminated), ``[batch]``.
        next_values: The quantiles of ``(s', a*)``, ``[batch, M]``.

    Returns:
        The target samples, ``[batch, M]``.
    """
    return reward[:, None] + discount[:, None] * next_values
