"""Returns over rollouts: Peng's Q(lambda) as PQN uses it (Gallici et al. 2024)."""

from __future__ import annotations

import torch


def q_lambda_returns(
    reward: torch.Tensor,
    discount: torch.Tensor,
    next_value: torch.Tensor,
    continues: torch.Tensor,
    lam: float,
) -> torch.Tensor:
    """Q(lambda) returns of a rollout, time first: every argument ``[T, N]`` (N envs).

    G_t = r_t + d_t * (v_t + lambda * c_t * (G_{t+1} - v_t)), with d_t = gamma * (1 -
    terminated_t), v_t = max_a Q(s_{t+1}, a) and c_t = 1 while the episode goes on into step
    t + 1 of the rollout (0 at a truncation, an episode's end, and the rollout's last step,
    where the return bootstraps from v_t alone). lambda = 0 gives one-step targets;
    lambda = 1 discounted rewards to the episode's end (or to the bootstrap at a cut).

    Args:
        reward: Rewards r_t, ``[T, N]``.
        discount: d_t = gamma * (1 - terminated_t), ``[T, N]``.
        next_value: v_t = max_a Q(s_{t+1}, a), ``[T, N]``.
        continues: c_t, 1 while the episode goes on into step t + 1 of the rollout, else 0, ``[T,
            N]``.
        lam: lambda, in [0, 1].

    Returns:
        The returns G_t, ``[T, N]``.

    Raises:
        ValueError: If ``lam`` is outside [0, 1] or the shapes differ or are not 2-D.
    """
    if not 0.0 <= lam <= 1.0:
        raise ValueError(f"lam must be in [0, 1], got {lam!r}")
    shapes = {tuple(t.shape) for t in (reward, discount, next_value, continues)}
    if len(shapes) != 1 or reward.dim() != 2:
        raise ValueError(f"reward, discount, next_value, continues must share [T, N], got {shapes}")
    returns = torch.empty_like(reward)
    following = next_value[-1]
    for t in range(reward.shape[0] - 1, -1, -1):
        value = next_value[t]
        mixed = value + lam * continues[t] * (following - value)
        returns[t] = reward[t] + discount[t] * mixed
        following = returns[t]
    return returns
