"""The offline methods' terms as pure tensor functions: CQL's penalty, BCQ's action filter,
REM's random convex mix, and behaviour cloning's cross-entropy."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def cql_penalty(q_values: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Discrete CQL's regulariser per row (Kumar et al. 2020, CQL(H)):
    ``logsumexp_a Q(s, a) - Q(s, a_data)``, which pushes every action's value down and the
    dataset's action's up, so that actions the data never took are not overestimated.
    Branching Q-values ``[batch, D, N]`` (MultiDiscrete actions ``[batch, D]``) get the
    penalty of each branch, summed over the branches (a short branch's -inf padding adds
    nothing to its logsumexp).

    Args:
        q_values: Q-values ``[batch, n_actions]`` (or ``[batch, D, N]``).
        action: The dataset's actions ``[batch]`` (or ``[batch, D]``).

    Returns:
        The penalty of every row, ``[batch]`` (>= 0: logsumexp is at least the max).
    """
    if q_values.dim() == 3:  # branching [batch, D, N]: per branch, summed (-inf pads ignored)
        chosen = q_values.gather(-1, action.long().unsqueeze(-1)).squeeze(-1)
        return (torch.logsumexp(q_values, dim=-1) - chosen).sum(dim=1)
    chosen = q_values.gather(1, action.long().unsqueeze(1)).squeeze(1)
    return torch.logsumexp(q_values, dim=1) - chosen


def bcq_allowed(logits: torch.Tensor, threshold: float) -> torch.Tensor:
    """Discrete BCQ's filter (Fujimoto et al. 2019): the actions whose behaviour probability
    relative to the likeliest action's, ``G(a|s) / max_a' G(a'|s)``, is above ``threshold``.

    The ratio of softmax probabilities is ``exp(logit_a - max logit)``, so the test is done on
    the logits (no softmax, no division). The likeliest action always passes (for a threshold
    below 1).

    Args:
        logits: The generative model's logits ``[batch, n_actions]``.
        threshold: tau in [0, 1): 0 allows every action (plain Q-learning); near 1 only the
            likeliest (behaviour cloning).

    Returns:
        ``[batch, n_actions]`` bool, True = allowed.

    Raises:
        ValueError: If ``threshold`` is not in [0, 1).
    """
    if not 0.0 <= threshold < 1.0:
        raise ValueError(f"threshold must be in [0, 1), got {threshold!r}")
    if threshold == 0.0:
        return torch.ones_like(logits, dtype=torch.bool)
    gap = logits - logits.max(dim=1, keepdim=True).values
    return gap > math.log(threshold)


def filtered_q(q_values: torch.Tensor, allowed: torch.Tensor) -> torch.Tensor:
    """``q_values`` with the disallowed actions at -inf (their argmax is an allowed action).

    Args:
        q_values: Q-values ``[batch, n_actions]``.
        allowed: ``[batch, n_actions]`` bool, True = allowed (at least one per row).

    Returns:
        The filtered Q-values, same shape.
    """
    return q_values.masked_fill(~allowed, float("-inf"))


def convex_weights(heads: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """REM's mixing weights (Agarwal et al. 2020): ``alpha_k = u_k / sum_j u_j`` with
    ``u_k ~ U(0, 1)``, a random point of the simplex.

    Args:
        heads: The number of heads K (>= 1).
        generator: The generator drawn from; None: torch's global one (saved in checkpoints).

    Returns:
        ``[heads]`` float32 weights, each >= 0, summing to 1.

    Raises:
        ValueError: If ``heads`` < 1.
    """
    if heads < 1:
        raise ValueError(f"heads must be >= 1, got {heads!r}")
    u = torch.rand(heads, generator=generator)
    return u / u.sum()


def convex_mix(head_values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``sum_k weights_k * Q_k``: the mixed Q-values of a multi-head ensemble.

    Args:
        head_values: Every head's Q-values ``[batch, n_actions, heads]``.
        weights: ``[heads]`` (one mix for the batch) or ``[batch, heads]`` (one per row).

    Returns:
        The mixed Q-values ``[batch, n_actions]``.
    """
    if weights.dim() == 1:
        return head_values @ weights
    return torch.einsum("bak,bk->ba", head_values, weights)


def cloning_loss(logits: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Behaviour cloning's per-row loss: the cross-entropy ``-log softmax(logits)[a_data]``.

    Args:
        logits: ``[batch, n_actions]``.
        action: The dataset's actions ``[batch]``.

    Returns:
        The per-row loss, ``[batch]``.
    """
    return F.cross_entropy(logits, action.long(), reduction="none")
