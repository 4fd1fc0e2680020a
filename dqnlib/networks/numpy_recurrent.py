"""The numpy acting path of recurrent Q-networks: an MLP torso, an LSTM or GRU cell and a
head computed in numpy on views of the live parameters, as ``numpy_forward`` does for
feed-forward ones (the same rules for the torso and head, the same checks that the views
are current). Activations are feature-major ``[features, batch]``; states batch-major
``[batch, state_size]`` as the network's ``step`` takes them.

The cell advances a state array in place (``step_``) and every gate op writes into buffers
kept per batch size, so an acting step allocates only what the torso and head do
(``python -m benchmarks run --only recurrent`` compares it with the feed-forward path). The
weights stay live views: a fused copy of them would be stale after a fused Adam step,
which bumps no tensor's version counter.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from dqnlib.networks.numpy_forward import (
    NumpyForward,
    _column,
    _has_hooks,
    _head,
    _torso,
    _UnsupportedError,
    _view,
)
from dqnlib.networks.recurrent import RecurrentCore, RecurrentQNetwork
from dqnlib.networks.torsos import MLPTorso

Cell = Callable[[np.ndarray, np.ndarray], None]
"""``(features [in, B], state [S, B])``: the state advanced in place."""


class _Buffers:
    """Work arrays for one batch size (made again when it changes): the gates ``[G, B]``
    and their views of S rows each, the hidden product ``[G, B]``, one ``[S, B]`` scratch."""

    def __init__(self, rows: int, size: int) -> None:
        self.rows, self.size, self.batch = rows, size, -1

    def of(self, batch: int) -> _Buffers:
        if batch != self.batch:
            self.batch, size = batch, self.size
            self.gates = np.empty((self.rows, batch), np.float32)
            self.hidden = np.empty((self.rows, batch), np.float32)
            self.gate = [self.gates[k : k + size] for k in range(0, self.rows, size)]
            self.work = np.empty((size, batch), np.float32)
        return self


def _lstm(w_ih: np.ndarray, w_hh: np.ndarray, b_ih, b_hh, size: int) -> Cell:
    """PyTorch's LSTM cell (gates i, f, g, o). sigmoid(x) = (tanh(x / 2) + 1) / 2, so one
    tanh over all four gates between a per-row scale and shift (1 and 0 on g's rows)."""
    half = np.full((4 * size, 1), 0.5, np.float32)
    half[2 * size : 3 * size] = 1.0
    shift = 1.0 - half  # 0.5 on i, f, o; 0 on g
    buffers = _Buffers(4 * size, size)

    def lstm(x: np.ndarray, state: np.ndarray) -> None:
        b = buffers.of(x.shape[1])
        h, c = state[:size], state[size:]
        gates = np.dot(w_ih, x, out=b.gates)
        gates += np.dot(w_hh, h, out=b.hidden)
        gates += b_ih
        gates += b_hh
        gates *= half
        np.tanh(gates, out=gates)
        gates *= half
        gates += shift
        i, f, g, o = b.gate
        c *= f
        c += np.multiply(i, g, out=b.work)
        np.tanh(c, out=h)
        h *= o

    return lstm


def _gru(w_ih: np.ndarray, w_hh: np.ndarray, b_ih, b_hh, size: int) -> Cell:
    """PyTorch's GRU cell (gates r, z, n): n = tanh(n_i + r n_h), h' = n + z (h - n)."""
    buffers = _Buffers(3 * size, size)
    two = 2 * size

    def gru(x: np.ndarray, h: np.ndarray) -> None:
        b = buffers.of(x.shape[1])
        gi = np.dot(w_ih, x, out=b.gates)
        gh = np.dot(w_hh, h, out=b.hidden)
        gi += b_ih
        gh += b_hh
        rz = gi[:two]
        rz += gh[:two]
        rz *= 0.5  # sigmoid, in place
        np.tanh(rz, out=rz)
        rz += 1.0
        rz *= 0.5
        r, z, n = b.gate  # n: the input part of n, then n
        n += np.multiply(gh[two:], r, out=b.work)
        np.tanh(n, out=n)
        h -= n
        h *= z
        h += n

    return gru


def _cell(core: RecurrentCore) -> Cell:
    """The core's step in numpy, advancing a feature-major state ``[S, B]`` in place."""
    cell = core.cell
    if type(cell) not in (nn.LSTMCell, nn.GRUCell) or cell.bias_ih is None:
        raise _UnsupportedError(cell)
    parts = (_view(cell.weight_ih), _view(cell.weight_hh))
    biases = (_column(cell.bias_ih), _column(cell.bias_hh))
    return (_lstm if core.kind == "lstm" else _gru)(*parts, *biases, core.size)


class NumpyRecurrentStep(NumpyForward):
    """``network.step(obs, state)`` in numpy for a ``RecurrentQNetwork`` of an ``MLPTorso``,
    a core with biases and a head ``NumpyForward`` knows (it keeps that class's checks that
    the views are current; called as a ``NumpyForward``, it is the network's forward: one
    step from the zero state).

    Args:
        network: The network (use ``NumpyRecurrentStep.of``, which checks its parts).
    """

    def __init__(self, network: RecurrentQNetwork) -> None:
        super().__init__(network)  # the staleness checks over every entry
        prepare, layers = _torso(network.torso)
        cell, head, size = _cell(network.core), _head(network.head), network.core.size

        def step_(obs: np.ndarray, state: np.ndarray) -> np.ndarray:
            h = prepare(obs)
            for op in layers:
                h = op(h)
            columns = state.T  # a view: the cell writes the new state into `state`
            cell(h, columns)
            out = columns[:size]
            for op in head:
                out = op(out)
            return np.ascontiguousarray(out.T)  # no copy at batch 1

        self._step_ = step_
        width = network.state_size
        self._run = lambda obs: step_(obs, np.zeros((len(obs), width), np.float32))

    @classmethod
    def of(cls, network: nn.Module) -> NumpyRecurrentStep | None:
        """The numpy step of ``network``, or None where it has no rule for a part.

        Args:
            network: Any Q-network.

        Returns:
            The evaluator, or None for a network that is not a ``RecurrentQNetwork`` of parts
                it knows with float32 CPU parameters and no hooks.
        """
        if type(network) is not RecurrentQNetwork or type(network.torso) is not MLPTorso:
            return None
        tensors = [*network.parameters(), *network.buffers()]
        if any(t.device.type != "cpu" or t.dtype != torch.float32 for t in tensors):
            return None
        if _has_hooks(network):
            return None
        try:
            return cls(network)
        except _UnsupportedError:
            return None

    def step_(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Q-values ``[batch, n_actions]``; ``state`` is advanced one step in place.

        Args:
            obs: Observations ``[batch, ...]``.
            state: States ``[batch, state_size]``, float32, written in place.
        """
        return self._step_(obs, state)

    def step(self, obs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q-values ``[batch, n_actions]`` and next states ``[batch, state_size]`` (``state``
        is left as it is).

        Args:
            obs: Observations ``[batch, ...]``.
            state: States ``[batch, state_size]``.
        """
        new = np.array(state, dtype=np.float32, order="C")
        return self._step_(obs, new), new
