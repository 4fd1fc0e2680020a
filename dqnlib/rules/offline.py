"""Offline rules beside CQL (``conservative``): behaviour cloning, discrete BCQ (Fujimoto
et al. 2019) and REM (Agarwal et al. 2020), from the pure terms of ``dqnlib.math.offline``."""

from __future__ import annotations

import torch
from torch import nn

from dqnlib.math.actions import masked, taken
from dqnlib.math.losses import LossFn, huber_loss
from dqnlib.math.offline import cloning_loss, convex_mix, convex_weights
from dqnlib.rules._common import distribution_of, td_stats, weighted_mean
from dqnlib.update_rule import RuleOutput, TensorBatch


class BehaviourCloningRule:
    """Behaviour cloning: the network's outputs are logits of the dataset's policy, learned by
    cross-entropy to the dataset's actions; acting greedily plays its likeliest action. No
    target network. Priorities are the per-row loss.
    """

    uses_target = False

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        logits = online(batch.obs)
        per_row = cloning_loss(logits, batch.action)
        loss = weighted_mean(per_row, batch.weights)
        if not with_stats:
            return RuleOutput(loss, per_row.detach(), {})
        agree = (logits.detach().argmax(1) == batch.action.long()).float().mean()
        return RuleOutput(loss, per_row.detach(), {"accuracy": agree})

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row cross-entropy without gradients.

        Args:
            online: The network.
            target: Unused (None).
            batch: The rows to score.

        Returns:
            ``[batch]`` losses.
        """
        with torch.no_grad():
            return cloning_loss(online(batch.obs), batch.action)

    def __repr__(self) -> str:
        return "BehaviourCloningRule()"


class BCQRule:
    """Discrete BCQ: ``huber(Q(s, a), r + discount * Q'(s', a*))`` with a* the online argmax
    over the actions the online behaviour model allows in s' (the ``bcq`` head's forward),
    plus the model's cross-entropy to the dataset's action and ``logit_penalty`` times the
    mean squared logit (the authors' code: 1e-2).

    Args:
        loss: The TD loss; default ``huber_loss``.
        logit_penalty: The weight of the squared logits (>= 0).

    Raises:
        ValueError: If ``logit_penalty`` < 0.
    """

    uses_target = True

    def __init__(self, loss: LossFn = huber_loss, logit_penalty: float = 1e-2) -> None:
        if not logit_penalty >= 0:
            raise ValueError(f"logit_penalty must be >= 0, got {logit_penalty!r}")
        self.loss, self.logit_penalty = loss, float(logit_penalty)

    def bootstrap(self, online: nn.Module, target: nn.Module, batch: TensorBatch) -> torch.Tensor:
        """The detached targets ``r + discount * Q'(s', a*)``.

        Args:
            online: The online network (its forward filters the actions).
            target: The target network (its Q-values evaluate a*).
            batch: The batch.

        Returns:
            ``[batch]`` targets.
        """
        with torch.no_grad():
            best = masked(online(batch.next_obs), batch.next_action_mask).argmax(1)
            q_next = distribution_of(target, "bcq", "bcq")(batch.next_obs)[..., 0]
            return batch.reward + batch.discount * taken(q_next, best)

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        if target is None:
            raise ValueError("BCQRule needs a target network (uses_target is True)")
        y = self.bootstrap(online, target, batch)
        q_all, logits = distribution_of(online, "bcq", "bcq")(batch.obs).unbind(-1)
        td_loss, td_error = self.loss(taken(q_all, batch.action), y, batch.weights)
        imitation = weighted_mean(cloning_loss(logits, batch.action), batch.weights)
        loss = td_loss + imitation + self.logit_penalty * logits.pow(2).mean()
        if not with_stats:
            return RuleOutput(loss, td_error, {})
        stats = {**td_stats(q_all, td_error), "imitation_loss": imitation.detach()}
        return RuleOutput(loss, td_error, stats)

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row |TD error| without gradients.

        Args:
            online: The online network.
            target: The target network.
            batch: The rows to score.

        Returns:
            ``[batch]`` |TD errors|.

        Raises:
            ValueError: If ``target`` is None.
        """
        if target is None:
            raise ValueError("BCQRule needs a target network (uses_target is True)")
        with torch.no_grad():
            q_all = distribution_of(online, "bcq", "bcq")(batch.obs)[..., 0]
            return (self.bootstrap(online, target, batch) - taken(q_all, batch.action)).abs()

    def __repr__(self) -> str:
        return f"BCQRule(loss={self.loss!r}, logit_penalty={self.logit_penalty})"


class REMRule:
    """Random Ensemble Mixture: every gradient step draws one convex mix ``alpha`` of the K
    heads (``convex_weights``, from torch's generator, saved in checkpoints) and learns
    ``huber(sum_k alpha_k Q_k(s, a), r + discount * max_a' sum_k alpha_k Q'_k(s', a'))``;
    acting uses the heads' mean (the ``multi_head`` head's forward).

    Args:
        loss: The TD loss; default ``huber_loss``.
    """

    uses_target = True

    def __init__(self, loss: LossFn = huber_loss) -> None:
        self.loss = loss

    def _target(self, target: nn.Module, batch: TensorBatch, weights: torch.Tensor) -> torch.Tensor:
        """The detached targets ``r + discount * max_a' sum_k alpha_k Q'_k(s', a')``."""
        with torch.no_grad():
            q_next = convex_mix(
                distribution_of(target, "rem", "multi_head")(batch.next_obs), weights
            )
            return batch.reward + batch.discount * masked(q_next, batch.next_action_mask).amax(1)

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        if target is None:
            raise ValueError("REMRule needs a target network (uses_target is True)")
        heads = distribution_of(online, "rem", "multi_head")(batch.obs)
        weights = convex_weights(heads.shape[-1]).to(heads.device, heads.dtype)
        q_all = convex_mix(heads, weights)
        loss, td_error = self.loss(
            taken(q_all, batch.action), self._target(target, batch, weights), batch.weights
        )
        return RuleOutput(loss, td_error, td_stats(q_all, td_error) if with_stats else {})

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row |TD error| of the heads' mean (the mix acting uses), without gradients.

        Args:
            online: The online network.
            target: The target network.
            batch: The rows to score.

        Returns:
            ``[batch]`` |TD errors|.

        Raises:
            ValueError: If ``target`` is None.
        """
        if target is None:
            raise ValueError("REMRule needs a target network (uses_target is True)")
        with torch.no_grad():
            heads = distribution_of(online, "rem", "multi_head")(batch.obs)
            weights = torch.full((heads.shape[-1],), 1.0 / heads.shape[-1], device=heads.device)
            y = self._target(target, batch, weights)
            return (y - taken(convex_mix(heads, weights), batch.action)).abs()

    def __repr__(self) -> str:
        return f"REMRule(loss={self.loss!r})"
