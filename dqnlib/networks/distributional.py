"""Distributional heads: features -> a distribution over returns per action, and its mean.

Each head's ``forward`` gives expected Q-values ``[batch, n_actions]`` (what acting,
evaluation, export and the divergence guard use); ``distribution`` gives what a
distributional rule learns from, atoms last: ``[batch, n_actions, n_atoms]``.

- ``CategoricalHead`` (C51, Bellemare et al. 2017): logits over a fixed support.
- ``QuantileHead`` (QR-DQN, Dabney et al. 2018a): values at the fixed fractions
  ``(2i + 1) / 2N``.
- ``ImplicitQuantileHead`` (IQN, Dabney et al. 2018b): values at fractions given per row.

All compose with the dueling decomposition (over atoms) and with noisy layers (``linear``).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from dqnlib.math.distributions import midpoint_fractions
from dqnlib.networks._checks import check_positive
from dqnlib.networks.heads import LinearFactory


def cosine_embedding(taus: torch.Tensor, size: int) -> torch.Tensor:
    """IQN's embedding of fractions: ``cos(pi * i * tau)`` for i = 0..size-1, ``[..., size]``.

    Args:
        taus: Fractions, any shape.
        size: The number of cosine terms.

    Returns:
        The embedding, ``taus``' shape + ``[size]``.
    """
    i = torch.arange(size, device=taus.device, dtype=taus.dtype)
    return torch.cos(math.pi * taus.unsqueeze(-1) * i)


class ActionOutputs(nn.Module):
    """features ``[..., in_features]`` -> ``[..., n_actions, n_outputs]``, optionally dueling:
    ``V + (A - mean_a A)`` (or ``- max_a A``) per output, from one layer giving [V, A_1..A_n].

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        n_outputs: Outputs per action (atoms, quantiles).
        dueling: Whether to combine a value and an advantage stream.
        aggregator: The dueling baseline, "mean" or "max".
        linear: The layer factory ``(in_features, out_features) -> module``; default ``nn.Linear``.

    Raises:
        ValueError: If a size is not a positive int or ``aggregator`` is unknown.
    """

    def __init__(
        self,
        in_features: int,
        n_actions: int,
        n_outputs: int,
        dueling: bool = False,
        aggregator: str = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        for name, value in (
            ("in_features", in_features),
            ("n_actions", n_actions),
            ("n_outputs", n_outputs),
        ):
            check_positive(name, value)
        if aggregator not in ("mean", "max"):
            raise ValueError(f"aggregator must be 'mean' or 'max', got {aggregator!r}")
        self.n_actions, self.n_outputs = n_actions, n_outputs
        self.dueling, self.aggregator = dueling, aggregator
        self.linear = linear(in_features, (n_actions + dueling) * n_outputs)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The outputs of every action.

        Args:
            features: Features ``[..., in_features]``.

        Returns:
            Outputs ``[..., n_actions, n_outputs]``.
        """
        out = self.linear(features)
        out = out.view(*out.shape[:-1], self.n_actions + self.dueling, self.n_outputs)
        if not self.dueling:
            return out
        value, advantage = out[..., :1, :], out[..., 1:, :]
        if self.aggregator == "mean":
            baseline = advantage.mean(dim=-2, keepdim=True)
        else:
            baseline = advantage.amax(dim=-2, keepdim=True)
        return value + advantage - baseline


class CategoricalHead(nn.Module):
    """C51: logits over ``atoms`` evenly spaced returns in [v_min, v_max] for each action.

    ``distribution(features)`` -> logits ``[B, A, atoms]``; ``forward`` -> ``sum_i p_i z_i``.
    ``support`` is the tensor of atoms.

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        atoms: The number of atoms (an int >= 2); default 51, as C51.
        v_min: The smallest atom.
        v_max: The largest atom (> ``v_min``).
        dueling: Whether to use the dueling decomposition (over atoms).
        aggregator: The dueling baseline, "mean" or "max".
        linear: The layer factory; default ``nn.Linear``.

    Raises:
        ValueError: If ``atoms`` < 2 or ``v_min`` < ``v_max`` are not finite numbers.
    """

    def __init__(
        self,
        in_features: int,
        n_actions: int,
        *,
        atoms: int = 51,
        v_min: float = -10.0,
        v_max: float = 10.0,
        dueling: bool = False,
        aggregator: str = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        if isinstance(atoms, bool) or not isinstance(atoms, int) or atoms < 2:
            raise ValueError(f"atoms must be an int >= 2, got {atoms!r}")
        if not (math.isfinite(v_min) and math.isfinite(v_max) and v_min < v_max):
            raise ValueError(f"v_min < v_max must be finite numbers, got {v_min!r}, {v_max!r}")
        self.outputs = ActionOutputs(in_features, n_actions, atoms, dueling, aggregator, linear)
        self.register_buffer("support", torch.linspace(v_min, v_max, atoms))

    def distribution(self, features: torch.Tensor) -> torch.Tensor:
        """The logits of a batch of features.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            Logits ``[B, A, atoms]``.
        """
        return self.outputs(features)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The expected Q-values of a batch of features.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            Expected Q-values ``[B, A]``.
        """
        return (self.distribution(features).softmax(-1) * self.support).sum(-1)


class QuantileHead(nn.Module):
    """QR-DQN: the return's values at the ``quantiles`` midpoint fractions, per action.

    ``distribution(features)`` -> ``[B, A, quantiles]``; ``forward`` -> their mean.
    ``fractions`` holds the midpoints ``(2i + 1) / 2N``.

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        quantiles: The number of quantiles N; default 200, as QR-DQN.
        dueling: Whether to use the dueling decomposition (over quantiles).
        aggregator: The dueling baseline, "mean" or "max".
        linear: The layer factory; default ``nn.Linear``.

    Raises:
        ValueError: If a size is not a positive int or ``aggregator`` is unknown.
    """

    def __init__(
        self,
        in_features: int,
        n_actions: int,
        *,
        quantiles: int = 200,
        dueling: bool = False,
        aggregator: str = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        check_positive("quantiles", quantiles)
        self.outputs = ActionOutputs(in_features, n_actions, quantiles, dueling, aggregator, linear)
        self.register_buffer("fractions", midpoint_fractions(quantiles))

    def distribution(self, features: torch.Tensor) -> torch.Tensor:
        """The quantile values of a batch of features.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            Values ``[B, A, quantiles]``.
        """
        return self.outputs(features)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The expected Q-values (the quantiles' mean) of a batch of features.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            Expected Q-values ``[B, A]``.
        """
        return self.distribution(features).mean(-1)


class ImplicitQuantileHead(nn.Module):
    """IQN: the return's value at fractions ``taus`` ``[B, N]`` given per row.

    The fractions are embedded (``cosine_embedding``, ``embedding`` terms, then a ReLU
    layer to the feature size), multiplied into the features, and mapped to one value per
    action: ``distribution(features, taus)`` -> ``[B, A, N]``. ``forward`` averages
    ``acting_samples`` (K) fractions: drawn uniformly per row in train mode (as the paper
    acts), the fixed midpoints ``(2i + 1) / 2K`` in eval mode (evaluation and export are
    deterministic).

    Args:
        in_features: The feature size.
        n_actions: The number of actions.
        embedding: The number of cosine terms of the fraction embedding; default 64, as IQN.
        acting_samples: K, the fractions ``forward`` averages over; default 32, as IQN.
        dueling: Whether to use the dueling decomposition.
        aggregator: The dueling baseline, "mean" or "max".
        linear: The layer factory; default ``nn.Linear``.

    Raises:
        ValueError: If a size is not a positive int or ``aggregator`` is unknown.
    """

    def __init__(
        self,
        in_features: int,
        n_actions: int,
        *,
        embedding: int = 64,
        acting_samples: int = 32,
        dueling: bool = False,
        aggregator: str = "mean",
        linear: LinearFactory = nn.Linear,
    ) -> None:
        super().__init__()
        check_positive("embedding", embedding)
        check_positive("acting_samples", acting_samples)
        self.embedding, self.acting_samples = embedding, acting_samples
        self.tau_layer = nn.Sequential(nn.Linear(embedding, in_features), nn.ReLU())
        self.outputs = ActionOutputs(in_features, n_actions, 1, dueling, aggregator, linear)
        self.register_buffer("eval_fractions", midpoint_fractions(acting_samples))

    def distribution(self, features: torch.Tensor, taus: torch.Tensor) -> torch.Tensor:
        """The values at per-row fractions.

        Args:
            features: Features ``[B, in_features]``.
            taus: Fractions in [0, 1], ``[B, N]``.

        Returns:
            Values ``[B, A, N]``.

        Raises:
            ValueError: If ``taus`` is not ``[B, N]`` (not checked while tracing).
        """
        if not torch.jit.is_tracing() and (taus.dim() != 2 or taus.shape[0] != features.shape[0]):
            raise ValueError(
                f"taus must be [batch, N] with batch {features.shape[0]}, got {list(taus.shape)}"
            )
        embedded = self.tau_layer(cosine_embedding(taus, self.embedding))  # [B, N, F]
        values = self.outputs(features.unsqueeze(1) * embedded)  # [B, N, A, 1]
        return values.squeeze(-1).transpose(1, 2)  # [B, A, N]

    def acting_fractions(self, batch: int, device: torch.device) -> torch.Tensor:
        """K fractions per row: uniform draws in train mode, the fixed midpoints in eval mode.

        Args:
            batch: The number of rows.
            device: Where to create them.

        Returns:
            Fractions ``[batch, acting_samples]``.
        """
        if self.training:
            return torch.rand(batch, self.acting_samples, device=device)
        return self.eval_fractions.expand(batch, -1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """The expected Q-values over ``acting_fractions``.

        Args:
            features: Features ``[B, in_features]``.

        Returns:
            Expected Q-values ``[B, A]``.
        """
        taus = self.acting_fractions(features.shape[0], features.device)
        return self.distribution(features, taus).mean(-1)
