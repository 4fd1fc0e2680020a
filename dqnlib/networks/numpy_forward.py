"""A fast acting path: the Q-values of small MLP Q-networks computed with numpy on the CPU.

A torch forward of a small MLP at batch 1 is mostly per-op dispatch (41-45 us for the
CartPole 4-256-256-2 network on this project's machine, up to 200 us on a slower host); the
same arithmetic in numpy costs a quarter of that (9-10 us here). ``NumpyForward.of(network)``
returns a numpy evaluator for the networks it knows and None for every other (CNNs, noisy
layers, IQN, dict observations, custom modules, GPU or non-float32 parameters, modules with
hooks), which then stay on torch.

The arrays it multiplies are views of the live parameters (``tensor.detach().numpy()`` shares
memory), so optimizer steps and ``load_state_dict``, which write in place, are seen without a
copy or a sync. A parameter replaced by a new tensor (``network.to(...)``, assignment) moves
its data pointer, and a submodule or parameter replaced by assignment changes the module's
entries: ``NumpyForward.current()`` notices both, and the caller builds a new one.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.networks.distributional import ActionOutputs, CategoricalHead, QuantileHead
from dqnlib.networks.heads import DuelingHead, QHead
from dqnlib.networks.q_network import QNetwork
from dqnlib.networks.torsos import MLPTorso
from dqnlib.spaces import as_tensors

Op = Callable[[np.ndarray], np.ndarray]
"""One step of the forward on feature-major activations ``[features, batch]``."""

# Activations are feature-major, ``[features, batch]``: a layer is then ``W @ h`` with the live
# C-ordered weight ``[out, in]``, for which OpenBLAS keeps its fast small-matrix kernel at
# small batches (row-major ``x @ W.T`` reads the weight transposed and leaves that kernel).
# np.dot, not @: the same product of 2-D arrays with less overhead per call
# (``python -m benchmarks run --only acting`` measures acting).


def _view(tensor: torch.Tensor) -> np.ndarray:
    return tensor.detach().numpy()


def _column(tensor: torch.Tensor) -> np.ndarray:
    """A vector parameter as a live ``[n, 1]`` view, to broadcast over the batch columns."""
    return _view(tensor).reshape(-1, 1)


def _linear(layer: nn.Module) -> Op:
    if type(layer) is not nn.Linear:
        raise _UnsupportedError(layer)
    weight = _view(layer.weight)
    if layer.bias is None:
        return lambda h: np.dot(weight, h)
    bias = _column(layer.bias)

    def linear(h: np.ndarray) -> np.ndarray:
        out = np.dot(weight, h)
        out += bias
        return out

    return linear


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _activation(layer: nn.Module) -> Op:
    kind = type(layer)
    if kind is nn.ReLU:
        return lambda x: np.maximum(x, 0.0, out=x)
    if kind is nn.Tanh:
        return lambda x: np.tanh(x, out=x)
    if kind is nn.Sigmoid:
        return _sigmoid
    if kind is nn.SiLU:
        return lambda x: x * _sigmoid(x)
    if kind is nn.LeakyReLU:
        slope = np.float32(layer.negative_slope)
        return lambda x: np.where(x > 0, x, x * slope)
    if kind is nn.ELU:
        alpha = np.float32(layer.alpha)
        return lambda x: np.where(x > 0, x, alpha * np.expm1(np.minimum(x, 0.0)))
    raise _UnsupportedError(layer)


def _layer_norm(layer: nn.LayerNorm) -> Op:
    if len(layer.normalized_shape) != 1:
        raise _UnsupportedError(layer)
    eps = np.float32(layer.eps)
    scale = shift = None
    if layer.weight is not None:
        scale = _column(layer.weight)
    if layer.bias is not None:
        shift = _column(layer.bias)

    def norm(h: np.ndarray) -> np.ndarray:
        centred = h - h.mean(axis=0, keepdims=True)
        out = centred / np.sqrt((centred * centred).mean(axis=0, keepdims=True) + eps)
        if scale is not None:
            out *= scale
        if shift is not None:
            out += shift
        return out

    return norm


def _layer(layer: nn.Module) -> Op:
    if type(layer) is nn.Linear:
        return _linear(layer)
    if type(layer) is nn.LayerNorm:
        return _layer_norm(layer)
    return _activation(layer)


def _chain(ops: list[Op]) -> Op:
    def run(h: np.ndarray) -> np.ndarray:
        for op in ops:
            h = op(h)
        return h

    return run


def _stream(module: nn.Module) -> Op:
    if type(module) is nn.Sequential:
        return _chain([_layer(layer) for layer in module])
    return _linear(module)


def _torso(torso: MLPTorso) -> tuple[Op, list[Op]]:
    """The torso's input cast (as ``MLPTorso.forward`` casts), made feature-major, and its
    layers."""
    scale = None
    if torso.input_scale is not None:
        scale = _view(torso.input_scale)

    def prepare(obs: np.ndarray) -> np.ndarray:
        x = obs if obs.ndim == 2 else obs.reshape(len(obs), -1)
        if x.dtype == np.uint8:
            x = x.astype(np.float32) / np.float32(255.0)
        elif x.dtype != np.float32:
            x = x.astype(np.float32)
        return (x if scale is None else x * scale).T

    return prepare, [_layer(layer) for layer in torso.layers]


def _baseline(advantage: np.ndarray, aggregator: str, axis: int) -> np.ndarray:
    if aggregator == "mean":
        return advantage.mean(axis=axis, keepdims=True)
    return advantage.max(axis=axis, keepdims=True)


def _dueling(head: DuelingHead) -> list[Op]:
    aggregator = head.aggregator
    if head.hidden is None:
        linear = _linear(head.linear)
        if aggregator == "mean":
            combine = _view(head.combine).T  # q = out @ combine, so q.T = combine.T @ out.T
            return [linear, lambda h: np.dot(combine, h)]

        def shared(h: np.ndarray) -> np.ndarray:
            out = linear(h)
            value, advantage = out[:1], out[1:]
            return value + (advantage - _baseline(advantage, aggregator, 0))

        return [shared]
    value_stream = _stream(head.value)
    advantage_stream = _stream(head.advantage)

    def streams(h: np.ndarray) -> np.ndarray:
        value, advantage = value_stream(h), advantage_stream(h)
        return value + (advantage - _baseline(advantage, aggregator, 0))

    return [streams]


def _outputs(outputs: ActionOutputs) -> Op:
    """The head's outputs batch-major, ``[batch, actions, n_outputs]``."""
    linear = _linear(outputs.linear)
    rows = outputs.n_actions + outputs.dueling
    dueling, aggregator = outputs.dueling, outputs.aggregator

    def run(h: np.ndarray) -> np.ndarray:
        out = linear(h).T.reshape(h.shape[1], rows, outputs.n_outputs)
        if not dueling:
            return out
        value, advantage = out[:, :1], out[:, 1:]
        return value + advantage - _baseline(advantage, aggregator, -2)

    return run


def _categorical(head: CategoricalHead) -> Op:
    logits_of = _outputs(head.outputs)
    support = _view(head.support)

    def run(h: np.ndarray) -> np.ndarray:
        logits = logits_of(h)
        weights = np.exp(logits - logits.max(axis=-1, keepdims=True))
        return ((weights * support).sum(-1) / weights.sum(-1)).T

    return run


def _head(head: nn.Module) -> list[Op]:
    kind = type(head)
    if kind is QHead:
        return [_linear(head.linear)]
    if kind is DuelingHead:
        return _dueling(head)
    if kind is CategoricalHead:
        return [_categorical(head)]
    if kind is QuantileHead:
        values = _outputs(head.outputs)
        return [lambda h: values(h).mean(-1).T]
    raise _UnsupportedError(head)


class _UnsupportedError(Exception):
    """A module the numpy forward has no rule for."""


def _has_hooks(network: nn.Module) -> bool:
    hooks = torch.nn.modules.module
    if hooks._global_forward_hooks or hooks._global_forward_pre_hooks:
        return True
    return any(m._forward_hooks or m._forward_pre_hooks for m in network.modules())


class NumpyForward:
    """``network(obs)`` in numpy for a ``QNetwork`` of an ``MLPTorso`` (``nn.Linear`` layers,
    ReLU/Tanh/Sigmoid/SiLU/LeakyReLU/ELU activations, optional LayerNorm) and a ``QHead``,
    ``DuelingHead``, ``CategoricalHead`` or ``QuantileHead`` (expected Q-values, as their
    ``forward``), with float32 parameters on the CPU. Call it with an observation array
    ``[batch, ...]``; it returns float32 Q-values ``[batch, n_actions]``.

    Args:
        network: The network, of the parts listed (use ``NumpyForward.of``, which checks them and
            the parameters).
    """

    def __init__(self, network: QNetwork) -> None:
        prepare, layers = _torso(network.torso)
        ops = [*layers, *_head(network.head)]
        self.network = network
        self._first = next(network.parameters())
        self._pointer = self._first.data_ptr()
        modules = list(network.modules())
        # What must stay the same object: every submodule, parameter and buffer entry.
        entries = [
            (entries, key, value)
            for module in modules
            for entries in (module._modules, module._parameters, module._buffers)
            for key, value in entries.items()
        ]
        self._entry_dicts = [entries for entries, _, _ in entries]
        self._entry_keys = [key for _, key, _ in entries]
        self._entry_values = [value for _, _, value in entries]
        # What must keep its size: the layer lists walked, and every hook registry (a hook
        # registered later must run, so torch must run the network).
        module_hooks = [d for m in modules for d in (m._forward_hooks, m._forward_pre_hooks)]
        global_hooks = [
            torch.nn.modules.module._global_forward_hooks,
            torch.nn.modules.module._global_forward_pre_hooks,
        ]
        layer_lists = [m._modules for m in modules if type(m) is nn.Sequential]
        self._registries = [*layer_lists, *module_hooks, *global_hooks]
        self._sizes = [len(registry) for registry in self._registries]

        def run(obs: np.ndarray) -> np.ndarray:
            h = prepare(obs)
            for op in ops:
                h = op(h)
            return np.ascontiguousarray(h.T)  # no copy at batch 1

        self._run = run

    @classmethod
    def of(cls, network: nn.Module) -> NumpyForward | None:
        """The numpy evaluator of ``network``, or None where it has no rule for a part.

        Args:
            network: Any Q-network.

        Returns:
            The evaluator, or None where a part, a parameter's device or dtype, or a hook has no
                numpy rule.
        """
        if type(network) is not QNetwork or type(network.torso) is not MLPTorso:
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

    def current(self) -> bool:
        """Whether the views still compute the network: False once its tensors were converted
        or moved (``.to()``, ``.double()``: the first weight's pointer changes) or a
        submodule, parameter or buffer was replaced, a layer added or a forward hook
        registered (under 1 us on the CartPole dueling network here)."""
        # map() walks the lists in C: a third of a Python loop's cost.
        found = map(dict.get, self._entry_dicts, self._entry_keys)
        return (
            self._first.data_ptr() == self._pointer
            and all(map(operator.is_, found, self._entry_values))
            and list(map(len, self._registries)) == self._sizes
        )

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self._run(obs)


NUMPY_MAX_BATCH = 64
"""The largest batch ``ActingForward`` computes in numpy, past which torch takes over
(OpenBLAS's small-matrix path stops paying; ``python -m benchmarks run --only acting``
compares the two at 1, 8 and 64 rows)."""


class ActingForward:
    """``network(obs)`` without gradients, for acting and evaluation: in numpy
    (``NumpyForward``) where it has a rule for the network and ``obs`` is a plain array of at
    most ``NUMPY_MAX_BATCH`` rows, through torch on ``device`` otherwise (``numpy=False``:
    always). Returns a tensor either way (numpy's result shares its memory).

    Args:
        device: Where torch computes the network (numpy only ever on the CPU).
        numpy: Whether the numpy path may be used (only with a CPU ``device``).
    """

    def __init__(self, device: torch.device | str = "cpu", numpy: bool = True) -> None:
        self.device = torch.device(device)
        self.numpy = numpy and self.device.type == "cpu"
        self._fast: NumpyForward | None = None
        self._unsupported: nn.Module | None = None

    def _numpy_forward(self, network: nn.Module) -> NumpyForward | None:
        fast = self._fast
        if fast is not None and fast.network is network and fast.current():
            return fast
        if network is self._unsupported:
            return None
        self._fast = NumpyForward.of(network)
        self._unsupported = network if self._fast is None else None
        return self._fast

    def __call__(self, network: nn.Module, obs: Any) -> torch.Tensor:
        if (
            self.numpy
            and type(obs) is np.ndarray
            and obs.dtype.names is None
            and obs.ndim >= 2
            and len(obs) <= NUMPY_MAX_BATCH
        ):
            fast = self._numpy_forward(network)
            if fast is not None:
                return torch.from_numpy(fast._run(obs))
        with torch.no_grad():
            return network(as_tensors(obs, self.device))
