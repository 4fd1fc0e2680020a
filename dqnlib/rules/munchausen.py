"""M-DQN's update rule (Vieillard et al. 2020)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from dqnlib.math.actions import taken
from dqnlib.math.losses import LossFn, huber_loss
from dqnlib.math.munchausen import Munchausen
from dqnlib.rules._common import td_stats
from dqnlib.update_rule import RuleOutput, TensorBatch


class MunchausenRule:
    """Munchausen-DQN: ``loss(Q(s, a), y)`` with the target (target network q', pi =
    softmax(q' / temperature))

        y = r + alpha * clip(temperature * log pi(a|s), l0, 0)
            + discount * sum_a' pi(a'|s') (q'(s', a') - temperature * log pi(a'|s')).

    ``munchausen`` holds alpha, temperature and l0 (a ``Munchausen`` or a mapping of its
    fields; the paper's 0.9, 0.03, -1 by default); ``loss`` a TD loss. No argmax is taken,
    so there is no Double variant. Priorities are the TD error.

    Args:
        munchausen: alpha, temperature and l0 (a ``Munchausen`` or a mapping of its fields); None:
            ``Munchausen()`` (0.9, 0.03, -1).
        loss: The TD loss ``(q_taken, target, weights) -> (loss, td_error)``; default
            ``huber_loss``.
    """

    uses_target = True

    def __init__(
        self,
        munchausen: Munchausen | Mapping[str, Any] | None = None,
        loss: LossFn = huber_loss,
    ) -> None:
        if isinstance(munchausen, Mapping):
            munchausen = Munchausen(**munchausen)
        self.munchausen = munchausen or Munchausen()
        self.loss = loss

    def target(self, target: nn.Module, batch: TensorBatch) -> torch.Tensor:
        """The M-DQN target of every row (no gradient).

        Args:
            target: The target network (run on ``obs`` and ``next_obs``).
            batch: The batch (its action masks honoured).

        Returns:
            The targets, ``[batch]``.
        """
        with torch.no_grad():
            return self.munchausen.target(
                batch.reward,
                batch.discount,
                batch.action,
                target(batch.obs),
                target(batch.next_obs),
                batch.next_action_mask,
                batch.action_mask,
            )

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        if target is None:
            raise ValueError("MunchausenRule needs a target network (uses_target is True)")
        q_all = online(batch.obs)
        y = self.target(target, batch)
        loss, td_error = self.loss(taken(q_all, batch.action), y, batch.weights)
        return RuleOutput(loss, td_error, td_stats(q_all, td_error) if with_stats else {})

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """The per-row TD error (target - Q(s, a)) without gradients.

        Args:
            online: The online network.
            target: The target network.
            batch: The rows to score.

        Returns:
            ``[batch]`` tensor of TD errors (their absolute value is the priority).

        Raises:
            ValueError: If ``target`` is None.
        """
        if target is None:
            raise ValueError("MunchausenRule needs a target network (uses_target is True)")
        with torch.no_grad():
            return self.target(target, batch) - taken(online(batch.obs), batch.action)

    def __repr__(self) -> str:
        return f"MunchausenRule(munchausen={self.munchausen!r}, loss={self.loss!r})"
