"""Input encoders for non-Box observations and the multi-input torso of Dict/Tuple spaces."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from dqnlib.networks.torsos import scale_inputs


class OneHot(nn.Module):
    """Integer observations -> concatenated one-hot vectors: ``Discrete`` (one value per row)
    and ``MultiDiscrete`` (one per component, component i over ``nvec[i]`` values from
    ``start[i]``). A value outside its range encodes as all zeros. Built from comparisons, so
    it exports to TorchScript and ONNX as it is.

    Args:
        nvec: The number of values of each component (each >= 1).
        start: The smallest value of each component; None: all 0.

    Raises:
        ValueError: If a count is < 1 or ``start`` has another length than ``nvec``.
    """

    def __init__(self, nvec: Sequence[int], start: Sequence[int] | None = None) -> None:
        super().__init__()
        nvec = [int(n) for n in nvec]
        if not nvec or min(nvec) < 1:
            raise ValueError(f"OneHot needs counts >= 1, got {nvec}")
        start = [0] * len(nvec) if start is None else [int(s) for s in start]
        if len(start) != len(nvec):
            raise ValueError(f"OneHot: {len(start)} starts for {len(nvec)} components")
        self.register_buffer("start", torch.tensor(start), persistent=False)
        self.register_buffer("count", torch.tensor(nvec), persistent=False)
        self.register_buffer("offset", torch.tensor([0, *nvec[:-1]]).cumsum(0), persistent=False)
        self.register_buffer("codes", torch.arange(sum(nvec)), persistent=False)
        self.out_features = sum(nvec)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The one-hot codes of a batch.

        Args:
            x: Integer values ``[batch]`` or ``[batch, ...]`` (flattened to one per component).

        Returns:
            float32 codes ``[batch, sum(nvec)]``.
        """
        local = x.reshape(x.shape[0], -1).long() - self.start
        inside = (local >= 0) & (local < self.count)
        code = torch.where(inside, local + self.offset, torch.full_like(local, -1))
        return (code.unsqueeze(-1) == self.codes).any(dim=1).float()


class FlatFloat(nn.Module):
    """A Box or MultiBinary entry -> float features ``[batch, prod(shape)]`` (uint8 / 255).

    Args:
        features: The entry's number of values, ``prod(shape)``.
    """

    def __init__(self, features: int) -> None:
        super().__init__()
        self.out_features = int(features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The entry flattened to float features.

        Args:
            x: Values ``[batch, ...]``.

        Returns:
            float32 features ``[batch, features]``.
        """
        return scale_inputs(x.reshape(x.shape[0], -1))


class MultiInputTorso(nn.Module):
    """The torso of Dict/Tuple observations (a dict of tensors by entry name).

    Image entries go through their own CNN each; every other entry is encoded (``OneHot``,
    ``FlatFloat``), the codes are concatenated and go through one shared ``mlp``; the image
    features and the MLP's are concatenated for the head (``out_features`` in all).

    Args:
        vector_names: The names of the non-image entries, in the order of ``vector_encoders``.
        vector_encoders: One encoder per vector entry (``OneHot``, ``FlatFloat``), each with
            ``out_features``.
        mlp: The MLP over the concatenated codes; None exactly when there is no vector entry.
        image_names: The names of the image entries, in the order of ``image_torsos``.
        image_torsos: One CNN per image entry.
        out_features: The size of the concatenated features.

    Raises:
        ValueError: If the names and modules do not pair up, or ``mlp`` is given without vector
            entries or missing with them.
    """

    def __init__(
        self,
        vector_names: Sequence[str],
        vector_encoders: Sequence[nn.Module],
        mlp: nn.Module | None,
        image_names: Sequence[str],
        image_torsos: Sequence[nn.Module],
        out_features: int,
    ) -> None:
        super().__init__()
        if len(vector_names) != len(vector_encoders) or len(image_names) != len(image_torsos):
            raise ValueError("MultiInputTorso: one name per encoder and per image torso")
        if bool(vector_names) != (mlp is not None):
            raise ValueError("MultiInputTorso: an mlp exactly when there are vector entries")
        self.vector_names = list(vector_names)
        self.vector_encoders = nn.ModuleList(vector_encoders)
        self.mlp = mlp
        self.image_names = list(image_names)
        self.image_torsos = nn.ModuleList(image_torsos)
        self.out_features = int(out_features)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """The concatenated features of a batch of dict observations.

        Args:
            obs: Tensors by entry name, each ``[batch, ...]``.

        Returns:
            Features ``[batch, out_features]`` (the MLP's first, then each image's).
        """
        parts: list[torch.Tensor] = []
        if self.mlp is not None:
            codes = [enc(obs[self.vector_names[i]]) for i, enc in enumerate(self.vector_encoders)]
            parts.append(self.mlp(torch.cat(codes, dim=1)))
        for i, cnn in enumerate(self.image_torsos):
            parts.append(cnn(obs[self.image_names[i]]))
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)
