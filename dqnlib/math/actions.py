"""Per-action values: the taken action's value and action masks, as pure tensor functions."""

from __future__ import annotations

import torch


def masked(q_values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """``q_values`` with disallowed actions (mask False) at -inf; unchanged when mask is None.

    A row with no allowed action (a state where the episode ends) is left as it is, so that
    its bootstrap stays finite (its discount is 0 when the transition is terminal).

    Args:
        q_values: Q-values ``[batch, n_actions]``.
        mask: ``[batch, n_actions]`` bool, True = allowed; None: all allowed.

    Returns:
        The masked Q-values, same shape.
    """
    if mask is None:
        return q_values
    mask = mask | ~mask.any(dim=1, keepdim=True)
    return q_values.masked_fill(~mask, float("-inf"))


def taken(q_values: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Q of the taken action per row: ``q_values[i, action[i]]``, shape [batch]; for
    branching Q-values ``[batch, D, N]`` and actions ``[batch, D]``, per branch ``[batch, D]``.

    Args:
        q_values: Q-values ``[batch, n_actions]`` (or ``[batch, D, N]``).
        action: Action indices ``[batch]`` (or ``[batch, D]``).

    Returns:
        The Q-values of the taken actions, ``[batch]`` (or ``[batch, D]``).
    """
    return q_values.gather(-1, action.long().unsqueeze(-1)).squeeze(-1)
