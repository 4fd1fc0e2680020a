"""R2D2's pure pieces (Kapturowski et al. 2019): the invertible value rescaling, a target rule
wrapped in it, and the per-sequence priority mix.

h(x) = sign(x) (sqrt(|x| + 1) - 1) + eps x squashes large returns so one network can fit
values of very different scales; its inverse is closed-form (Pohlen et al. 2018, Prop. A.2),
so a rescaled target is y = h(r + discount * h^-1(Q'(s', a*))).
"""

from __future__ import annotations

import torch

from dqnlib.math.targets import TargetRule

RESCALE_EPS = 1e-3
"""R2D2's eps of the value rescaling."""


def value_rescale(x: torch.Tensor, eps: float = RESCALE_EPS) -> torch.Tensor:
    """h(x) = sign(x) (sqrt(|x| + 1) - 1) + eps x, elementwise.

    Args:
        x: Values, any shape.
        eps: The linear term's weight (> 0 keeps h invertible with a Lipschitz inverse).

    Returns:
        h(x), same shape.
    """
    return torch.sign(x) * (torch.sqrt(x.abs() + 1.0) - 1.0) + eps * x


def inverse_value_rescale(x: torch.Tensor, eps: float = RESCALE_EPS) -> torch.Tensor:
    """h^-1(x) = sign(x) (((sqrt(1 + 4 eps (|x| + 1 + eps)) - 1) / (2 eps))^2 - 1), elementwise.

    Args:
        x: Rescaled values, any shape.
        eps: The eps of the ``value_rescale`` inverted (> 0).

    Returns:
        h^-1(x), same shape.

    Raises:
        ValueError: If ``eps`` is not > 0 (h has no closed-form inverse then).
    """
    if not eps > 0:
        raise ValueError(f"eps must be > 0 for the inverse value rescaling, got {eps}")
    root = (torch.sqrt(1.0 + 4.0 * eps * (x.abs() + 1.0 + eps)) - 1.0) / (2.0 * eps)
    return torch.sign(x) * (root * root - 1.0)


class RescaledTarget:
    """A target rule in rescaled value space: y = h(inner(r, discount, h^-1(Q'), Q_online')).

    The networks learn h(Q); h^-1 is increasing, so the inner rule's argmax (DQN's max,
    Double DQN's online argmax) picks the same action on h^-1(Q') as on Q'.

    Args:
        inner: The target rule in unscaled values (``DQNTarget``, ``DoubleDQNTarget``, ...).
        eps: The rescaling's eps.
    """

    def __init__(self, inner: TargetRule, eps: float = RESCALE_EPS) -> None:
        self.inner, self.eps = inner, float(eps)
        self.needs_online_next = inner.needs_online_next

    def __call__(
        self,
        reward: torch.Tensor,
        discount: torch.Tensor,
        q_next_target: torch.Tensor,
        q_next_online: torch.Tensor | None,
    ) -> torch.Tensor:
        unscaled = inverse_value_rescale(q_next_target, self.eps)
        return value_rescale(self.inner(reward, discount, unscaled, q_next_online), self.eps)

    def __repr__(self) -> str:
        return f"RescaledTarget({self.inner!r}, eps={self.eps})"


def sequence_priorities(td_error: torch.Tensor, mask: torch.Tensor, eta: float) -> torch.Tensor:
    """R2D2's priority of each sequence: eta max_t |delta_t| + (1 - eta) mean_t |delta_t| over
    its trained steps (``mask``); a sequence with no such step gets 0.

    Args:
        td_error: TD errors ``[batch, time]`` (any value where ``mask`` is False).
        mask: ``[batch, time]`` bool, True for the steps that count.
        eta: The weight of the max, in [0, 1] (R2D2: 0.9).

    Returns:
        ``[batch]`` priorities.

    Raises:
        ValueError: If ``eta`` is outside [0, 1] or the shapes differ.
    """
    if not 0.0 <= eta <= 1.0:
        raise ValueError(f"eta must be in [0, 1], got {eta}")
    if td_error.shape != mask.shape or td_error.dim() != 2:
        raise ValueError(
            f"td_error and mask must both be [batch, time], got {list(td_error.shape)} and "
            f"{list(mask.shape)}"
        )
    mask = mask.bool()
    size = td_error.abs().where(mask, torch.zeros((), dtype=td_error.dtype))
    count = mask.sum(dim=1)
    mean = size.sum(dim=1) / count.clamp(min=1)
    return eta * size.amax(dim=1) + (1.0 - eta) * mean
