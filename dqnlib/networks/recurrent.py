"""Recurrent Q-networks (DRQN, R2D2): a feed-forward torso, an LSTM or GRU core, any head.

The recurrent state is one tensor per env, ``[batch, state_size]``: an LSTM's h and c side by
side (``2 * size``), a GRU's h (``size``). One tensor is what an actor carries per env, what a
sequence replay stores at each sequence's start and what an exported network takes and
returns. The head sees the core's output h, so every head of ``dqnlib.networks`` (plain,
dueling, C51, QR, IQN, noisy, branching) composes with it unchanged.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Literal

import torch
from torch import nn

from dqnlib.networks._checks import check_positive

CoreKind = Literal["lstm", "gru"]
CORES = ("lstm", "gru")


class RecurrentCore(nn.Module):
    """One LSTM or GRU cell over torso features, its state one tensor (see the module).

    Args:
        kind: ``lstm`` or ``gru``.
        in_features: The torso's feature size.
        size: The hidden size (the head's input size).

    Raises:
        ValueError: If ``kind`` is unknown or a size is not a positive int.
    """

    __constants__: ClassVar[list[str]] = ["is_lstm"]  # TorchScript compiles only its branch

    def __init__(self, kind: CoreKind, in_features: int, size: int) -> None:
        super().__init__()
        if kind not in CORES:
            raise ValueError(f"recurrent must be one of {CORES}, got {kind!r}")
        check_positive("in_features", in_features)
        check_positive("recurrent_size", size)
        self.kind, self.size, self.is_lstm = kind, int(size), kind == "lstm"
        cell = nn.LSTMCell if kind == "lstm" else nn.GRUCell
        self.cell = cell(in_features, size)
        self.state_size = 2 * size if kind == "lstm" else size

    def forward(self, features: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """One step: the next state of each row.

        Args:
            features: Torso features ``[batch, in_features]``.
            state: The states ``[batch, state_size]``.

        Returns:
            The next states ``[batch, state_size]`` (the output h is ``output(state)``).
        """
        if self.is_lstm:
            h, c = self.cell(features, (state[:, : self.size], state[:, self.size :]))
            return torch.cat([h, c], dim=1)
        return self.cell(features, state)

    def sequence(
        self, features: torch.Tensor, state: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Whole sequences in one fused op (torch's LSTM/GRU kernels, on the cell's own
        weights): what stepping ``forward`` one step at a time gives.

        Args:
            features: Torso features ``[batch, time, in_features]``.
            state: The start states ``[batch, state_size]``.

        Returns:
            Outputs h ``[batch, time, size]`` and the states after the last step.
        """
        cell = self.cell
        weights = [cell.weight_ih, cell.weight_hh, cell.bias_ih, cell.bias_hh]
        h = state[:, : self.size].unsqueeze(0).contiguous()
        flags = (True, 1, 0.0, self.training, False, True)  # biases, layers, dropout, ...
        if self.is_lstm:
            c = state[:, self.size :].unsqueeze(0).contiguous()
            out, h, c = torch.lstm(features, (h, c), weights, *flags)
            return out, torch.cat([h[0], c[0]], dim=1)
        out, h = torch.gru(features, h, weights, *flags)
        return out, h[0]

    def output(self, state: torch.Tensor) -> torch.Tensor:
        """The output h of states ``[batch, state_size]`` (``[batch, size]``, a view).

        Args:
            state: The states.
        """
        return state[:, : self.size]


def _flat(obs: torch.Tensor | Mapping[str, torch.Tensor]) -> torch.Tensor | dict:
    """``[B, T, ...]`` observations as ``[B * T, ...]`` (entry by entry for dicts)."""
    if isinstance(obs, Mapping):
        return {name: value.flatten(0, 1) for name, value in obs.items()}
    return obs.flatten(0, 1)


def _time_shape(obs: torch.Tensor | Mapping[str, torch.Tensor]) -> tuple[int, int]:
    first = next(iter(obs.values())) if isinstance(obs, Mapping) else obs
    return int(first.shape[0]), int(first.shape[1])


class RecurrentQNetwork(nn.Module):
    """torso -> recurrent core -> head, over single steps or whole sequences.

    ``step(obs, state)`` is one acting step of a batch of envs; ``unroll(obs, state)`` the
    core's outputs over a batch of sequences (what a sequence rule feeds the head);
    ``forward(obs)`` the Q-values of single observations from the zero state (what a
    feed-forward caller gets).

    Args:
        torso: The feed-forward module from observations to features ``[batch, features]``.
        core: The ``RecurrentCore`` over those features.
        head: The module from the core's output ``[batch, core.size]`` to Q-values (optionally
            with ``distribution`` and ``support``).
    """

    __jit_unused_properties__: ClassVar[list[str]] = ["support"]
    recurrent = True

    def __init__(self, torso: nn.Module, core: RecurrentCore, head: nn.Module) -> None:
        super().__init__()
        self.torso, self.core, self.head = torso, core, head

    @property
    def state_size(self) -> int:
        """The size of one env's recurrent state."""
        return self.core.state_size

    def initial_state(self, batch: int, device: torch.device | str | None = None) -> torch.Tensor:
        """Zero states ``[batch, state_size]`` (an episode's start).

        Args:
            batch: The number of rows.
            device: Where; None: the network's parameters' device.

        Returns:
            The zero states.
        """
        if device is None:
            device = next(self.parameters()).device
        return torch.zeros(batch, self.state_size, device=device)

    def step(self, obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of a batch of envs: their Q-values and next states.

        Args:
            obs: Observations ``[batch, ...]``.
            state: The states before them, ``[batch, state_size]``.

        Returns:
            Q-values ``[batch, n_actions]`` and the states after the step.
        """
        state = self.core(self.torso(obs), state)
        return self.head(self.core.output(state)), state

    def unroll(
        self,
        obs: torch.Tensor,
        state: torch.Tensor,
        detach_at: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The core's outputs over sequences ``[B, T, ...]`` from start states ``[B, S]``.

        ``detach_at[b] = k`` cuts the gradient into sequence b's state before its step k (a
        burn-in of k steps that only warms the state, R2D2's stop-gradient); k = 0 or k >= T
        cuts nothing that carries a gradient.

        Args:
            obs: Observations ``[B, T, ...]`` (a dict of such tensors for a multi-input torso).
            state: The start states ``[B, state_size]``.
            detach_at: ``[B]`` int64 step indices, or None for no cut.

        Returns:
            Outputs h ``[B, T, core.size]``.
        """
        batch, steps = _time_shape(obs)
        features = self.torso(_flat(obs)).view(batch, steps, -1)
        if detach_at is None or not bool((detach_at > 0).any()):  # no cut: one fused kernel
            return self.core.sequence(features, state)[0]
        # One group per cut: its burn-in fused without gradients, the rest fused with them.
        rows, pieces = [], []
        for cut in torch.unique(detach_at.clamp(max=steps)).tolist():
            group = (detach_at.clamp(max=steps) == cut).nonzero().squeeze(1)
            start, parts = state[group], []
            if cut > 0:
                with torch.no_grad():
                    burnt, start = self.core.sequence(features[group, :cut], start)
                parts.append(burnt)
            if cut < steps:
                parts.append(self.core.sequence(features[group, cut:], start)[0])
            rows.append(group)
            pieces.append(torch.cat(parts, dim=1))
        order = torch.cat(rows)
        return torch.cat(pieces)[torch.argsort(order)]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The Q-values of single observations, each from the zero state.

        Args:
            obs: Observations ``[batch, ...]``.

        Returns:
            Q-values ``[batch, n_actions]``.
        """
        features = self.torso(obs)
        state = torch.zeros(features.shape[0], self.state_size, device=features.device)
        return self.head(self.core.output(self.core(features, state)))

    @property
    def support(self) -> torch.Tensor:
        """The categorical head's atoms."""
        return self.head.support


def is_recurrent(network: nn.Module) -> bool:
    """Whether ``network`` carries a recurrent state (a ``RecurrentQNetwork``).

    Args:
        network: Any Q-network.
    """
    return isinstance(network, RecurrentQNetwork)
