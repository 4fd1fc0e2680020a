"""C51's update rule (Bellemare et al. 2017): cross-entropy to the projected target."""

from __future__ import annotations

import torch
from torch import nn

from dqnlib.math.actions import masked
from dqnlib.math.distributions import categorical_projection
from dqnlib.rules._common import distribution_of, per_row_output, rows
from dqnlib.update_rule import RuleOutput, TensorBatch


class CategoricalRule:
    """Categorical DQN: minimise the cross-entropy between the projection of
    ``r + discount * z`` under the target network's distribution of ``(s', a*)`` and the online
    distribution of ``(s, a)``.

    The network gives logits ``distribution(obs)`` ``[B, A, atoms]`` and ``support``
    (``network.head 'categorical'``); ``forward`` its expected Q. ``double``: a* is the online
    network's argmax (Double DQN), else the target's. Priorities are the per-row KL divergence
    (Hessel et al. 2018, Rainbow). Disallowed next actions are never chosen as a*.

    Args:
        double: Whether the online network picks a* (Double DQN); False: the target network's
            expected Q does.
    """

    uses_target = True

    def __init__(self, double: bool = True) -> None:
        self.double = bool(double)

    def target(self, online: nn.Module, target: nn.Module, batch: TensorBatch) -> torch.Tensor:
        """The projected target distribution of every row, ``[B, atoms]`` (no gradient).

        Args:
            online: The online network (picks a* when ``double``).
            target: The target network, with ``distribution`` (logits) and ``support``.
            batch: The batch.

        Returns:
            The target probabilities on the target network's support, ``[B, atoms]``.

        Raises:
            TypeError: If a network has no ``distribution``.
        """
        with torch.no_grad():
            support = target.support
            probs = distribution_of(target, "categorical", "categorical")(batch.next_obs)
            probs = probs.softmax(-1)
            selector = online(batch.next_obs) if self.double else (probs * support).sum(-1)
            best = masked(selector, batch.next_action_mask).argmax(1)
            return categorical_projection(support, rows(probs, best), batch.reward, batch.discount)

    def _losses(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> tuple[torch.Tensor, ...]:
        if target is None:
            raise ValueError("CategoricalRule needs a target network (uses_target is True)")
        wanted = self.target(online, target, batch)
        logits = distribution_of(online, "categorical", "categorical")(batch.obs)
        log_p = rows(logits, batch.action).log_softmax(-1)
        cross_entropy = -(wanted * log_p).sum(1)
        kl = cross_entropy.detach() + torch.xlogy(wanted, wanted).sum(1)
        return cross_entropy, kl, logits

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        cross_entropy, kl, logits = self._losses(online, target, batch)
        q_all = (logits.detach().softmax(-1) * online.support).sum(-1) if with_stats else None
        return per_row_output(cross_entropy, kl, batch, q_all, "cross_entropy")

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """The per-row KL divergence of the online distribution from the projected target,
        without gradients.

        Args:
            online: The online network.
            target: The target network.
            batch: The rows to score.

        Returns:
            ``[B]`` tensor of KL divergences.

        Raises:
            ValueError: If ``target`` is None.
        """
        with torch.no_grad():
            return self._losses(online, target, batch)[1]

    def __repr__(self) -> str:
        return f"CategoricalRule(double={self.double})"
