"""Feature extractors ("torsos"): observation batch -> feature vector [batch, out_features]."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import torch
from torch import nn

from dqnlib.networks._checks import check_positive


def scale_inputs(x: torch.Tensor) -> torch.Tensor:
    """Cast observations to float32: uint8 -> x / 255, other types (bool, integers, float64)
    -> float32.

    Args:
        x: Observations of any dtype.

    Returns:
        float32 observations, same shape.
    """
    if x.dtype == torch.float32:
        return x
    if x.dtype == torch.uint8:
        return x.float().div_(255.0)
    return x.float()


class ScaleInputs(nn.Module):
    """`scale_inputs` as a module, the first layer of the CNN torsos."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``scale_inputs(x)``.

        Args:
            x: Observations of any dtype.
        """
        return scale_inputs(x)


class ChannelsFirst(nn.Module):
    """Permute an image batch from [B, H, W, C] to [B, C, H, W]."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The images with channels first.

        Args:
            x: Images ``[B, H, W, C]``.

        Returns:
            The same images ``[B, C, H, W]`` (a view).
        """
        return x.permute(0, 3, 1, 2)


def _input_scale_tensor(input_scale: float | Sequence[float], in_features: int) -> torch.Tensor:
    """`input_scale` as a float32 vector of `in_features` factors, each finite and > 0."""
    values = [input_scale] if isinstance(input_scale, numbers.Real) else list(input_scale)
    if len(values) == 1:
        values = values * in_features
    if len(values) != in_features:
        raise ValueError(
            f"input_scale has {len(values)} factors; the observation has {in_features} features "
            "(give one factor per feature, or one for all)"
        )
    real = all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in values)
    if not (real and all(math.isfinite(v) and v > 0 for v in values)):
        raise ValueError(f"input_scale factors must be finite numbers > 0, got {values!r}")
    return torch.tensor([float(v) for v in values], dtype=torch.float32)


class MLPTorso(nn.Module):
    """Fully connected torso: `scale_inputs`, all dims after the batch dim flattened, an
    optional fixed per-feature `input_scale`, then `layers` (Linear + activation per hidden
    size; with `layer_norm`, Linear + LayerNorm + activation, as PQN's networks).

    `input_scale` multiplies each observation feature by a constant (a buffer, saved with the
    weights): a fixed input normalisation, for vector observations whose features differ in
    scale by orders of magnitude (CartPole's pole angle against its velocities).

    The forward walks `layers` itself, without a module call for the container, the cast or
    the flatten: on a small network each module call's overhead is a visible share of an
    update (``benchmarks/update_throughput.py`` times updates).

    Args:
        in_features: The number of observation features (after flattening).
        hidden_sizes: The width of each hidden layer; default two of 256.
        activation: The activation module class; default ``nn.ReLU``.
        input_scale: One factor for all features or one per feature (finite, > 0); None: no scaling.
        layer_norm: Whether to put a LayerNorm between each Linear and its activation.

    Raises:
        ValueError: If a size is not a positive int or ``input_scale`` has the wrong length or a bad
            factor.
    """

    def __init__(
        self,
        in_features: int,
        hidden_sizes: Sequence[int] = (256, 256),
        activation: type[nn.Module] = nn.ReLU,
        input_scale: float | Sequence[float] | None = None,
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        check_positive("in_features", in_features)
        hidden_sizes = tuple(hidden_sizes)
        for size in hidden_sizes:
            check_positive("hidden_sizes", size)
        scale = None if input_scale is None else _input_scale_tensor(input_scale, in_features)
        self.register_buffer("input_scale", scale)
        layers: list[nn.Module] = []
        previous = in_features
        for size in hidden_sizes:
            norm = [nn.LayerNorm(size)] if layer_norm else []
            layers += [nn.Linear(previous, size), *norm, activation()]
            previous = size
        self.layers = nn.Sequential(*layers)
        self.out_features = previous

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The features of a batch of observations.

        Args:
            obs: Observations ``[batch, ...]`` (flattened after the batch dim).

        Returns:
            Features ``[batch, out_features]`` (the last hidden size; ``in_features`` without hidden
                layers).
        """
        x = scale_inputs(obs if obs.dim() == 2 else obs.flatten(1))
        if self.input_scale is not None:
            x = x * self.input_scale
        for layer in self.layers:
            x = layer(x)
        return x


def _conv_out(size: int, kernel: int, stride: int) -> int:
    return (size - kernel) // stride + 1


def _conv(channels: int, out: int, kernel: int, stride: int, norm: bool) -> list[nn.Module]:
    """Conv + ReLU; with ``norm``, a layer norm over each output map (GroupNorm of one group)."""
    layers: list[nn.Module] = [nn.Conv2d(channels, out, kernel_size=kernel, stride=stride)]
    return [*layers, nn.GroupNorm(1, out), nn.ReLU()] if norm else [*layers, nn.ReLU()]


def _dense(in_features: int, out: int, norm: bool) -> list[nn.Module]:
    """Linear + ReLU; with ``norm``, LayerNorm between them."""
    return [nn.Linear(in_features, out), *([nn.LayerNorm(out)] if norm else []), nn.ReLU()]


class NatureCNN(nn.Module):
    """The conv stack + 512-unit linear layer of Mnih et al. (2015), on CHW images
    (``layer_norm``: each layer normalised before its ReLU, as PQN's networks).

    Built for 84x84 frames; any height/width >= 36 works, but the published
    hyperparameters assume frames resized to 84x84 (e.g. by the Atari wrappers).

    Args:
        in_channels: Image channels (e.g. 4 stacked frames).
        height: Image height in pixels (>= 36).
        width: Image width in pixels (>= 36).
        layer_norm: Whether to normalise each layer before its ReLU.

    Raises:
        ValueError: If ``in_channels`` is not a positive int or the image is smaller than 36x36.
    """

    def __init__(
        self, in_channels: int, height: int = 84, width: int = 84, layer_norm: bool = False
    ) -> None:
        super().__init__()
        check_positive("in_channels", in_channels)
        if height < 36 or width < 36:
            raise ValueError(f"NatureCNN needs height and width >= 36, got {height}x{width}")
        h, w = height, width
        for kernel, stride in ((8, 4), (4, 2), (3, 1)):
            h, w = _conv_out(h, kernel, stride), _conv_out(w, kernel, stride)
        self.layers = nn.Sequential(
            ScaleInputs(),
            *_conv(in_channels, 32, 8, 4, layer_norm),
            *_conv(32, 64, 4, 2, layer_norm),
            *_conv(64, 64, 3, 1, layer_norm),
            nn.Flatten(),
            *_dense(64 * h * w, 512, layer_norm),
        )
        self.out_features = 512

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The features of a batch of images.

        Args:
            obs: Images ``[B, C, H, W]`` (uint8 pixels are divided by 255).

        Returns:
            Features ``[B, 512]``.
        """
        return self.layers(obs)


class SmallCNN(nn.Module):
    """One 3x3 conv (16 channels) + 128-unit linear layer, for tiny CHW images such as MinAtar
    (``layer_norm``: each layer normalised before its ReLU).

    Args:
        in_channels: Image channels.
        height: Image height (>= 3).
        width: Image width (>= 3).
        layer_norm: Whether to normalise each layer before its ReLU.

    Raises:
        ValueError: If ``in_channels`` is not a positive int or the image is smaller than 3x3.
    """

    def __init__(self, in_channels: int, height: int, width: int, layer_norm: bool = False) -> None:
        super().__init__()
        check_positive("in_channels", in_channels)
        if height < 3 or width < 3:
            raise ValueError(f"SmallCNN needs height and width >= 3, got {height}x{width}")
        self.layers = nn.Sequential(
            ScaleInputs(),
            *_conv(in_channels, 16, 3, 1, layer_norm),
            nn.Flatten(),
            *_dense(16 * (height - 2) * (width - 2), 128, layer_norm),
        )
        self.out_features = 128

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The features of a batch of images.

        Args:
            obs: Images ``[B, C, H, W]``.

        Returns:
            Features ``[B, 128]``.
        """
        return self.layers(obs)
