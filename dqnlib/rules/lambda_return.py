"""PQN's update rule: regress Q(s, a) onto returns computed before the epochs."""

from __future__ import annotations

import torch
from torch import nn

from dqnlib.math.actions import taken
from dqnlib.math.losses import LossFn, mse_loss
from dqnlib.rules._common import td_stats
from dqnlib.update_rule import RuleOutput, TensorBatch

RETURNS = "returns"
"""The ``TensorBatch.extras`` key holding each row's return (``RolloutSchedule`` fills it)."""


class LambdaReturnRule:
    """``loss(Q(s, a), G)`` with G the row's precomputed return (``batch.extras['returns']``,
    e.g. Q(lambda) returns of a rollout). No target network (``uses_target`` False): the
    returns were bootstrapped from the online network when the rollout ended (PQN, Gallici
    et al. 2024). ``loss`` defaults to the squared error, as PQN's.

    Args:
        loss: The loss ``(q_taken, returns, weights) -> (loss, error)``; default ``mse_loss``
            (PQN's).
    """

    uses_target = False

    def __init__(self, loss: LossFn = mse_loss) -> None:
        self.loss = loss

    @staticmethod
    def returns(batch: TensorBatch) -> torch.Tensor:
        """The batch's returns, or a ValueError saying where they come from.

        Args:
            batch: The batch, with ``extras['returns']``.

        Returns:
            The returns, ``[batch]``.

        Raises:
            ValueError: If the batch has no returns.
        """
        if RETURNS not in batch.extras:
            raise ValueError(
                "LambdaReturnRule learns from batch.extras['returns'] (a RolloutSchedule fills "
                "it); this batch has none: use it with learner 'rollout'"
            )
        return batch.extras[RETURNS]

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        q_all = online(batch.obs)
        loss, error = self.loss(taken(q_all, batch.action), self.returns(batch), batch.weights)
        return RuleOutput(loss, error, td_stats(q_all, error) if with_stats else {})

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """The per-row error (return - Q(s, a)) without gradients.

        Args:
            online: The online network.
            target: Unused (the rule has no target network).
            batch: The rows, with ``extras['returns']``.

        Returns:
            ``[batch]`` tensor of errors (their absolute value is the priority).

        Raises:
            ValueError: If the batch has no returns.
        """
        with torch.no_grad():
            return self.returns(batch) - taken(online(batch.obs), batch.action)

    def __repr__(self) -> str:
        return f"LambdaReturnRule(loss={self.loss!r})"
