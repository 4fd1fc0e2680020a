"""Quantile rules: QR-DQN (fixed fractions) and IQN (sampled fractions), with M-IQN."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch
from torch import nn

from dqnlib.math.actions import masked
from dqnlib.math.distributions import midpoint_fractions, quantile_huber_loss, quantile_target
from dqnlib.math.munchausen import Munchausen
from dqnlib.rules._common import distribution_of, per_row_output, rows
from dqnlib.update_rule import RuleOutput, TensorBatch


def _check_kappa(kappa: float) -> float:
    if not kappa >= 0:
        raise ValueError(f"kappa must be >= 0, got {kappa!r}")
    return float(kappa)


class _QuantileLearning:
    """The quantile rules' shared call: the per-row quantile Huber loss of ``_losses`` is the
    loss (importance-weighted) and the priority."""

    uses_target = True
    _losses: Callable[..., tuple[torch.Tensor, torch.Tensor]]  # (per-row loss, [B, A, N])

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        per_row, values = self._losses(online, target, batch)
        q_all = values.detach().mean(-1) if with_stats else None
        return per_row_output(per_row, per_row, batch, q_all, "quantile_loss")

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        with torch.no_grad():
            return self._losses(online, target, batch)[0]


class QuantileRule(_QuantileLearning):
    """QR-DQN (Dabney et al. 2018a): the quantile Huber loss between the online quantiles of
    ``(s, a)`` at the midpoints ``(2i + 1) / 2N`` and the targets ``r + discount * theta_j``
    of the target network's quantiles of ``(s', a*)``.

    The network gives ``distribution(obs)`` ``[B, A, N]`` (``network.head 'quantile'``).
    ``kappa``: the Huber threshold (0: plain quantile regression). ``double``: a* is the
    online argmax, else the target's. Priorities are the per-row loss.

    Args:
        kappa: The Huber threshold of the quantile loss (>= 0; 0: plain quantile regression).
        double: Whether the online network picks a* (Double DQN); False: the target's mean quantile
            does.

    Raises:
        ValueError: If ``kappa`` < 0.
    """

    def __init__(self, kappa: float = 1.0, double: bool = True) -> None:
        self.kappa, self.double = _check_kappa(kappa), bool(double)

    def target(self, online: nn.Module, target: nn.Module, batch: TensorBatch) -> torch.Tensor:
        """Target samples of every row, ``[B, N]`` (no gradient).

        Args:
            online: The online network (picks a* when ``double``).
            target: The target network, with ``distribution(obs)`` ``[B, A, N]``.
            batch: The batch.

        Returns:
            The target samples, ``[B, N]``.

        Raises:
            TypeError: If the target network has no ``distribution``.
        """
        with torch.no_grad():
            values = distribution_of(target, "quantile", "quantile")(batch.next_obs)
            selector = online(batch.next_obs) if self.double else values.mean(-1)
            best = masked(selector, batch.next_action_mask).argmax(1)
            return quantile_target(batch.reward, batch.discount, rows(values, best))

    def _losses(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> tuple[torch.Tensor, ...]:
        if target is None:
            raise ValueError("QuantileRule needs a target network (uses_target is True)")
        wanted = self.target(online, target, batch)
        values = distribution_of(online, "quantile", "quantile")(batch.obs)
        fractions = midpoint_fractions(values.shape[-1], values.device)
        per_row = quantile_huber_loss(rows(values, batch.action), wanted, fractions, self.kappa)
        return per_row, values

    def __repr__(self) -> str:
        return f"QuantileRule(kappa={self.kappa}, double={self.double})"


class ImplicitQuantileRule(_QuantileLearning):
    """IQN (Dabney et al. 2018b): ``n`` online fractions and ``n_target`` target fractions
    drawn uniformly per row, the quantile Huber loss between them.

    The network gives ``distribution(obs, taus)`` ``[B, A, len(taus)]`` for fractions
    ``taus`` ``[B, N]`` and a forward of expected Q over K fractions (``network.head
    'implicit_quantile'``). ``double``: a* is the online argmax, else the target's.
    ``munchausen`` (a ``Munchausen`` or its fields as a mapping) makes it M-IQN (Vieillard
    et al. 2020): the log-policy bonus on the reward, and the soft next value over every
    action's target samples instead of a*'s (``double`` then plays no part). Fractions come
    from torch's generator (saved in the agent's checkpoints). The |Q| stats (what the
    divergence guard reads) are the mean over the ``n`` sampled training fractions: an
    estimate of the expected Q.

    Args:
        n: Online fractions sampled per row (an int >= 1).
        n_target: Target fractions sampled per row (an int >= 1).
        kappa: The Huber threshold of the quantile loss (>= 0; 0: plain quantile regression).
        double: Whether the online network picks a* (Double DQN); False: the target's mean sample
            does. Ignored with ``munchausen``.
        munchausen: M-IQN's constants (a ``Munchausen`` or a mapping of its fields); None: plain
            IQN.

    Raises:
        ValueError: If ``n`` or ``n_target`` is not an int >= 1, or ``kappa`` < 0.
    """

    def __init__(
        self,
        n: int = 64,
        n_target: int = 64,
        kappa: float = 1.0,
        double: bool = True,
        munchausen: Munchausen | Mapping[str, Any] | None = None,
    ) -> None:
        for name, value in (("n", n), ("n_target", n_target)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        self.n, self.n_target = n, n_target
        self.kappa, self.double = _check_kappa(kappa), bool(double)
        if isinstance(munchausen, Mapping):
            munchausen = Munchausen(**munchausen)
        self.munchausen = munchausen

    def target(self, online: nn.Module, target: nn.Module, batch: TensorBatch) -> torch.Tensor:
        """Target samples of every row, ``[B, n_target]`` (no gradient).

        Args:
            online: The online network (picks a* when ``double`` and not ``munchausen``).
            target: The target network, with ``distribution(obs, taus)``.
            batch: The batch.

        Returns:
            The target samples, ``[B, n_target]``.

        Raises:
            TypeError: If the target network has no ``distribution``.
        """
        with torch.no_grad():
            distribution = distribution_of(target, "implicit_quantile", "implicit_quantile")
            taus = torch.rand(len(batch), self.n_target, device=batch.reward.device)
            values = distribution(batch.next_obs, taus)  # [B, A, N']
            if self.munchausen is not None:
                return self._munchausen_target(target, batch, values)
            selector = online(batch.next_obs) if self.double else values.mean(-1)
            best = masked(selector, batch.next_action_mask).argmax(1)
            return quantile_target(batch.reward, batch.discount, rows(values, best))

    def _munchausen_target(
        self, target: nn.Module, batch: TensorBatch, values: torch.Tensor
    ) -> torch.Tensor:
        m = self.munchausen
        pi, entropy = m.next_weights(values.mean(-1), batch.next_action_mask)  # [B, A]
        allowed = (pi > 0)[:, :, None]
        soft = (pi[:, :, None] * torch.where(allowed, values - entropy[:, :, None], 0.0)).sum(1)
        bonus = m.bonus(target(batch.obs), batch.action, batch.action_mask)
        return (batch.reward + bonus)[:, None] + batch.discount[:, None] * soft

    def _losses(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> tuple[torch.Tensor, ...]:
        if target is None:
            raise ValueError("ImplicitQuantileRule needs a target network (uses_target is True)")
        wanted = self.target(online, target, batch)
        taus = torch.rand(len(batch), self.n, device=batch.reward.device)
        distribution = distribution_of(online, "implicit_quantile", "implicit_quantile")
        values = distribution(batch.obs, taus)  # [B, A, N]
        per_row = quantile_huber_loss(rows(values, batch.action), wanted, taus, self.kappa)
        return per_row, values

    def __repr__(self) -> str:
        return (
            f"ImplicitQuantileRule(n={self.n}, n_target={self.n_target}, kappa={self.kappa}, "
            f"double={self.double}, munchausen={self.munchausen!r})"
        )
