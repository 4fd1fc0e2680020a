"""The update-rule seam: a rule sees the networks and the whole batch and returns a loss.

The agent keeps what every rule shares (optimizer step, clipping, target sync, counters); a rule
decides what the loss is. The rules themselves live in ``dqnlib.rules`` (``TDRule``: DQN and
Double DQN from the pure functions of ``dqnlib.math``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch
from torch import nn

from dqnlib._moved import moved_name
from dqnlib.spaces import Observation


@dataclass(slots=True)
class TensorBatch:
    """A batch as tensors on the learner's device; every tensor has leading dim batch.

    ``discount`` is gamma^m * (1 - terminated); ``weights`` are importance weights or None
    when every row weighs the same (uniform sampling). ``indices`` and ``partition`` stay on
    the host (replay slots and the part each row came from, 0 = main). ``action_mask`` and
    ``next_action_mask`` ([batch, n_actions] bool, True = allowed) are optional fields a rule
    should honour when present. ``obs``/``next_obs`` are one tensor, or a dict of tensors by
    entry name for Dict/Tuple observation spaces (``dqnlib.spaces``): rules pass them to the
    networks as they are.

    A batch of sequences (recurrent rules) has a time axis after the batch axis in ``obs``
    (``[batch, time + 1, ...]``; ``next_obs`` is the same tensor), ``action``, ``reward``,
    ``discount`` and ``mask`` (``[batch, time]``, the steps trained on); ``state`` holds each
    sequence's start state and ``extras["bootstrap"]`` each step's bootstrap slot. ``weights``,
    ``indices`` and ``partition`` stay per sequence.

    Args:
        obs: Observations ``[batch, ...]``: a tensor, or a dict of tensors by entry name.
        action: Actions taken, ``[batch]`` (``[batch, branches]`` for MultiDiscrete actions).
        reward: The n-step discounted reward sums, ``[batch]``.
        discount: gamma^m * (1 - terminated), ``[batch]``.
        next_obs: The observations m steps later, shaped as ``obs``.
        weights: Importance weights ``[batch]``; None: every row weighs the same.
        indices: The rows' replay slots (host array), for ``update_priorities``; None when not from
            a replay.
        partition: The part each row came from (host array, 0 = main); None for a replay of one
            part.
        action_mask: ``[batch, n_actions]`` bool, True = allowed in ``obs``; None: all allowed.
        next_action_mask: The same for ``next_obs``; None: all allowed.
        extras: Further per-row tensors by name for rules that need them (the rollout learner's
            ``returns``, a sequence's ``bootstrap``); default empty.
        mask: ``[batch, time]`` bool, the steps a sequence trains on; None for transitions.
        state: ``[batch, state_size]`` recurrent start states; None for transitions.
    """

    obs: Observation
    action: torch.Tensor
    reward: torch.Tensor
    discount: torch.Tensor
    next_obs: Observation
    weights: torch.Tensor | None = None
    indices: np.ndarray | None = None
    partition: np.ndarray | None = None
    action_mask: torch.Tensor | None = None
    next_action_mask: torch.Tensor | None = None
    extras: dict[str, torch.Tensor] = field(default_factory=dict)
    mask: torch.Tensor | None = None
    state: torch.Tensor | None = None

    def __len__(self) -> int:
        return len(self.reward)


class RuleOutput(NamedTuple):
    """What one rule call returns.

    ``loss``: the scalar to minimise. ``priorities``: per-row tensor whose absolute value
    becomes each row's new replay priority (e.g. the TD error), or None. ``stats``: detached
    scalar tensors (only when asked for; read on the host at the logging interval).

    Attributes:
        loss: The scalar loss to minimise.
        priorities: ``[batch]`` tensor whose absolute value becomes each row's new priority, or
            None.
        stats: Detached scalar tensors by name (empty unless asked for with ``with_stats``).
    """

    loss: torch.Tensor
    priorities: torch.Tensor | None
    stats: Mapping[str, torch.Tensor]


@runtime_checkable
class UpdateRule(Protocol):
    """``rule(online, target, batch, with_stats) -> RuleOutput``.

    ``uses_target``: whether the agent keeps a target network (False: ``target`` is None, as
    in PQN). ``priorities(online, target, batch)``: per-row priorities without gradients, for
    an actor that prioritises its own transitions (Ape-X). A rule with random parts draws from
    torch's generator, which the agent saves in its checkpoints.

    Optional capability: ``branching = True`` says the rule takes branching Q-values
    ``[batch, D, N]`` and actions ``[batch, D]`` (MultiDiscrete actions); a rule without it is
    refused for them (``supports_branching``).
    """

    uses_target: bool

    def __call__(
        self,
        online: nn.Module,
        target: nn.Module | None,
        batch: TensorBatch,
        with_stats: bool = False,
    ) -> RuleOutput: ...

    def priorities(
        self, online: nn.Module, target: nn.Module | None, batch: TensorBatch
    ) -> torch.Tensor:
        """Per-row priorities of ``batch`` without gradients (an actor's own transitions).

        Args:
            online: The online network.
            target: The target network, or None for a rule with ``uses_target = False``.
            batch: The rows to score.

        Returns:
            ``[batch]`` tensor of priorities (its absolute value is used), computed without
                gradients.
        """
        ...


def supports_branching(part: object) -> bool:
    """Whether a rule or learner declares ``branching = True`` (MultiDiscrete actions).

    Args:
        part: An update rule or a learner.
    """
    return getattr(part, "branching", False) is True


def __getattr__(name: str) -> Any:
    """Names that lived here in 0.2 (``TDRule``, ``masked``, ``taken``, ``td_stats``)."""
    return moved_name(__name__, name)
