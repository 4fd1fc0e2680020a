"""NoisyNets (Fortunato et al. 2018): linear layers with factorised Gaussian weight noise.

Exploration comes from the noise instead of epsilon. The agent resamples the noise of every
layer that has ``resample_noise`` (``noisy_layers``) before each acting step and, for the online
and the target network independently, before each update; in eval mode the layers use their
mean weights.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import torch
import torch.nn.functional as F
from torch import nn

from dqnlib.networks._checks import check_positive


@runtime_checkable
class Resamplable(Protocol):
    """A module whose random parameters are redrawn by ``resample_noise()``."""

    def resample_noise(self) -> None: ...


def noisy_layers(network: nn.Module) -> list[nn.Module]:
    """The modules of ``network`` that draw noise (``Resamplable``), in module order.

    Args:
        network: The network searched (itself included).

    Returns:
        The modules with ``resample_noise``.
    """
    return [m for m in network.modules() if isinstance(m, Resamplable)]


def _scaled_noise(size: int, device: torch.device) -> torch.Tensor:
    """f(x) = sign(x) sqrt(|x|) of standard normal draws (the paper's factorisation)."""
    x = torch.randn(size, device=device)
    return x.sign() * x.abs().sqrt()


class NoisyLinear(nn.Module):
    """y = (mu_W + sigma_W * (f(e_out) f(e_in)^T)) x + mu_b + sigma_b * f(e_out).

    Factorised noise: ``in_features + out_features`` draws per sample. ``mu`` starts uniform in
    +-1/sqrt(in_features), ``sigma`` at ``sigma0 / sqrt(in_features)`` (sigma0 = 0.5 in the
    paper). The noise lives in buffers (saved in checkpoints, so a resumed run continues on
    the same sample) and is drawn from torch's generator by ``resample_noise``; eval mode
    uses the mean weights.

    Args:
        in_features: Input size.
        out_features: Output size.
        sigma0: The initial noise scale (finite, >= 0; 0 starts noiseless); sigma starts at sigma0 /
            sqrt(in_features).

    Raises:
        ValueError: If a size is not a positive int or ``sigma0`` is negative or not finite.
    """

    def __init__(self, in_features: int, out_features: int, sigma0: float = 0.5) -> None:
        super().__init__()
        check_positive("in_features", in_features)
        check_positive("out_features", out_features)
        if not (math.isfinite(sigma0) and sigma0 >= 0):
            raise ValueError(f"sigma0 must be a finite number >= 0, got {sigma0!r}")
        self.in_features, self.out_features, self.sigma0 = in_features, out_features, sigma0
        bound = 1.0 / math.sqrt(in_features)
        sigma = sigma0 / math.sqrt(in_features)
        shape = (out_features, in_features)
        self.weight_mu = nn.Parameter(torch.empty(shape).uniform_(-bound, bound))
        self.weight_sigma = nn.Parameter(torch.full((out_features, in_features), sigma))
        self.bias_mu = nn.Parameter(torch.empty(out_features).uniform_(-bound, bound))
        self.bias_sigma = nn.Parameter(torch.full((out_features,), sigma))
        self.register_buffer("noise_in", torch.zeros(in_features))
        self.register_buffer("noise_out", torch.zeros(out_features))
        self.resample_noise()

    def resample_noise(self) -> None:
        """Draw a new factorised noise sample."""
        device = self.weight_mu.device
        self.noise_in.copy_(_scaled_noise(self.in_features, device))
        self.noise_out.copy_(_scaled_noise(self.out_features, device))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The layer's output: with the current noise in train mode, the mean weights in eval mode.

        Args:
            x: Inputs ``[..., in_features]``.

        Returns:
            Outputs ``[..., out_features]``.
        """
        if not self.training:
            return F.linear(x, self.weight_mu, self.bias_mu)
        weight = torch.addcmul(
            self.weight_mu, self.weight_sigma, torch.outer(self.noise_out, self.noise_in)
        )
        bias = torch.addcmul(self.bias_mu, self.bias_sigma, self.noise_out)
        return F.linear(x, weight, bias)

    def extra_repr(self) -> str:
        sizes = f"in_features={self.in_features}, out_features={self.out_features}"
        return f"{sizes}, sigma0={self.sigma0}"
