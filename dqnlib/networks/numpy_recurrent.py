"""The numpy acting path of recurrent Q-networks: an MLP torso, an LSTM or GRU cell and a
head computed in numpy on views of the live parameters, as ``numpy_forward`` does for
feed-forward ones (the same rules for the torso and head, the same checks that the views
are current). Activations are feature-major ``[features, batch]``; states batch-major
``[batch, state_size]`` as the network's ``step`` takes them.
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

Cell = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``(features [in, B], state [S, B]) -> next state [S, B]``."""


def _sigmoid_(x: np.ndarray) -> np.ndarray:
    """sigmoid(x) = (tanh(x / 2) + 1) / 2, in place (fewer array ops than 1 / (1 + e^-x))."""
    x *= 0.5
    np.tanh(x, out=x)
    x += 1.0
    x *= 0.5
    return x


def _cell(core: RecurrentCore) -> Cell:
    """The core's step in numpy (PyTorch's gate order: LSTM i, f, g, o; GRU r, z, n)."""
    cell = core.cell
    if type(cell) not in (nn.LSTMCell, nn.GRUCell) or cell.bias_ih is None:
        raise _UnsupportedError(cell)
    w_ih, w_hh = _view(cell.weight_ih), _view(cell.weight_hh)
    b_ih, b_hh = _column(cell.bias_ih), _column(cell.bias_hh)
    size = core.size

    if core.kind == "lstm":

        def lstm(x: np.ndarray, state: np.ndarray) -> np.ndarray:
            gates = np.dot(w_ih, x)
            gates += np.dot(w_hh, state[:size])
            gates += b_ih
            gates += b_hh
            g = np.tanh(gates[2 * size : 3 * size])
            gates = _sigmoid_(gates)  # i, f and o (g's slot is unused now)
            out = np.empty_like(state)
            c = out[size:]
            np.multiply(gates[size : 2 * size], state[size:], out=c)
            c += gates[:size] * g
            np.multiply(gates[3 * size :], np.tanh(c), out=out[:size])
            return out

        return lstm

    def gru(x: np.ndarray, h: np.ndarray) -> np.ndarray:
        gi, gh = np.dot(w_ih, x), np.dot(w_hh, h)
        gi += b_ih
        gh += b_hh
        rz = _sigmoid_(gi[: 2 * size] + gh[: 2 * size])
        n = gh[2 * size :] * rz[:size]
        n += gi[2 * size :]
        np.tanh(n, out=n)
        z = rz[size:]
        return n + z * (h - n)  # (1 - z) n + z h

    return gru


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

        def step(obs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            h = prepare(obs)
            for op in layers:
                h = op(h)
            new = cell(h, state.T.astype(np.float32, copy=False))
            out = new[:size]
            for op in head:
                out = op(out)
            return np.ascontiguousarray(out.T), np.ascontiguousarray(new.T)

        self._step = step
        width = network.state_size
        self._run = lambda obs: step(obs, np.zeros((len(obs), width), np.float32))[0]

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

    def step(self, obs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q-values ``[batch, n_actions]`` and next states ``[batch, state_size]``.

        Args:
            obs: Observations ``[batch, ...]``.
            state: States ``[batch, state_size]``.
        """
        return self._step(obs, state)
