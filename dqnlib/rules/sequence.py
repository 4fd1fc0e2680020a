"""Any update rule over a batch of sequences: the recurrent network is unrolled here, and the
rule of one step (TD, Double, C51, QR, IQN, Munchausen) learns on the trained steps.

The unroll lives in the rule: a sequence batch (``SequenceReplay``) brings observations
``[B, T + 1, ...]``, each sequence's start state and a mask of the steps trained on. The
online network is unrolled with gradients (cut before each sequence's first trained step,
so the burn-in only warms the state), the target network without; the trained steps then
form an ordinary batch of rows whose ``obs`` and ``next_obs`` are indices into those
unrolled outputs (an ``action_mask`` observation entry's masks picked at the same slots),
and the networks the inner rule sees map indices to head outputs. The inner rule's loss,
targets and stats are unchanged; its per-row priorities are mixed into one per sequence
(R2D2's eta max + (1 - eta) mean).
"""

from __future__ import annotations

from typing import Any, Literal, Protocol

import torch
from torch import nn

from dqnlib.math.recurrent import sequence_priorities
from dqnlib.update_rule import RuleOutput, TensorBatch, UpdateRule

InitialState = Literal["stored", "zero"]


class SequenceNetwork(Protocol):
    """What the rule needs of a recurrent network (``RecurrentQNetwork`` has it)."""

    head: nn.Module

    def unroll(
        self, obs: Any, state: torch.Tensor, detach_at: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The core's outputs ``[B, T, H]`` of sequences ``obs`` from start states ``state``.

        Args:
            obs: Observations ``[B, T, ...]``.
            state: Start states ``[B, S]``.
            detach_at: ``[B]`` steps before which the gradient into the state is cut.
        """
        ...


class _Outputs:
    """A network's head over unrolled outputs, called with row indices: what an inner rule
    calls as its network (``net(idx)``, ``net.distribution(idx, ...)``, ``net.support``)."""

    def __init__(self, network: SequenceNetwork, outputs: torch.Tensor) -> None:
        self.head, self.outputs = network.head, outputs

    def __call__(self, index: torch.Tensor) -> torch.Tensor:
        return self.head(self.outputs[index])

    def distribution(self, index: torch.Tensor, *args: torch.Tensor) -> torch.Tensor:
        return self.head.distribution(self.outputs[index], *args)

    @property
    def support(self) -> torch.Tensor:
        return self.head.support


def _at(per_slot: torch.Tensor | None, index: torch.Tensor) -> torch.Tensor | None:
    """Rows ``index`` of a per-slot tensor ``[B, T + 1, ...]`` (an action mask), or None."""
    return None if per_slot is None else per_slot.flatten(0, 1)[index]


def _first_trained(mask: torch.Tensor) -> torch.Tensor:
    """Each sequence's first trained step (its burn-in length), ``[B]`` int64."""
    return mask.int().argmax(dim=1)


class SequenceRule:
    """``inner`` over a batch of sequences (see the module).

    Args:
        inner: The rule of one step (e.g. ``TDRule``: DQN or Double DQN targets, with value
            rescaling or not).
        eta: The priority mix's weight of the max over a sequence's |TD errors| (R2D2: 0.9).
        initial_state: ``stored``: each sequence starts from the actor's state stored with it
            (R2D2); ``zero``: from the zero state (DRQN's, R2D2's ablation).

    Raises:
        ValueError: If ``eta`` is outside [0, 1] or ``initial_state`` is unknown.
    """

    def __init__(
        self, inner: UpdateRule, eta: float = 0.9, initial_state: InitialState = "stored"
    ) -> None:
        if not 0.0 <= eta <= 1.0:
            raise ValueError(f"eta must be in [0, 1], got {eta}")
        if initial_state not in ("stored", "zero"):
            raise ValueError(f"initial_state must be 'stored' or 'zero', got {initial_state!r}")
        self.inner, self.eta, self.initial_state = inner, float(eta), initial_state
        self.uses_target = inner.uses_target
        self.branching = getattr(inner, "branching", False) is True

    def start_state(self, batch: TensorBatch) -> torch.Tensor:
        """The states the unroll starts from: the stored ones, or zeros.

        Args:
            batch: A sequence batch (``state`` set).

        Returns:
            ``[B, S]`` start states.

        Raises:
            ValueError: If the batch has no time axis (no ``mask`` or ``state``).
        """
        if batch.mask is None or batch.state is None:
            raise ValueError(
                "a sequence rule needs a batch of sequences (mask and state set: a "
                "SequenceReplay's), got a batch of transitions"
            )
        if self.initial_state == "zero":
            return torch.zeros_like(batch.state)
        return batch.state

    def rows(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> tuple[_Outputs, _Outputs | None, TensorBatch, torch.Tensor]:
        """The unrolled networks and the trained steps as a batch of rows.

        Args:
            online: The online recurrent network.
            target: The target recurrent network, or None.
            batch: A sequence batch.

        Returns:
            The online and target heads over their outputs (called with row indices), the
            rows' batch (``obs``/``next_obs`` are indices), and the rows' (sequence, step)
            positions ``[rows, 2]``.
        """
        state = self.start_state(batch)
        mask = batch.mask.bool()
        steps = mask.shape[1]
        online_out = online.unroll(batch.obs, state, detach_at=_first_trained(mask))
        online_view = _Outputs(online, online_out.flatten(0, 1))
        target_view = None
        if target is not None:
            with torch.no_grad():
                target_out = target.unroll(batch.obs, state)
            target_view = _Outputs(target, target_out.flatten(0, 1))
        where = mask.nonzero()
        seq, step = where[:, 0], where[:, 1]
        width = steps + 1  # observation slots per sequence
        bootstrap = batch.extras["bootstrap"][seq, step]
        weights = None if batch.weights is None else batch.weights[seq]
        here, there = seq * width + step, seq * width + bootstrap
        rows = TensorBatch(
            here,
            batch.action[seq, step],
            batch.reward[seq, step],
            batch.discount[seq, step],
            there,
            weights,
            action_mask=_at(batch.action_mask, here),
            next_action_mask=_at(batch.next_action_mask, there),
        )
        return online_view, target_view, rows, where

    def _mix(
        self, per_row: torch.Tensor | None, where: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor | None:
        if per_row is None:
            return None
        errors = torch.zeros(mask.shape, dtype=per_row.dtype, device=per_row.device)
        errors[where[:, 0], where[:, 1]] = per_row.detach().abs()
        return sequence_priorities(errors, mask.bool(), self.eta)

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput:
        online_view, target_view, rows, where = self.rows(online, target, batch)
        out = self.inner(online_view, target_view, rows, with_stats)
        return RuleOutput(out.loss, self._mix(out.priorities, where, batch.mask), out.stats)

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-sequence priorities (the mix of the inner rule's), without gradients.

        Args:
            online: The online recurrent network.
            target: The target recurrent network, or None.
            batch: A sequence batch.

        Returns:
            ``[B]`` priorities.
        """
        with torch.no_grad():
            online_view, target_view, rows, where = self.rows(online, target, batch)
            per_row = self.inner.priorities(online_view, target_view, rows)
        return self._mix(per_row, where, batch.mask)

    def __repr__(self) -> str:
        return f"SequenceRule({self.inner!r}, eta={self.eta}, initial_state={self.initial_state!r})"
