"""Export a trained Q-network for use outside Python training code: TorchScript or ONNX.

TorchScript files load in any PyTorch (Python or C++ ``torch::jit::load``) without dqnlib;
ONNX files run in any ONNX runtime (needs the ``onnx`` package to write). Both map a batch of
observations ``[batch, *observation_shape]`` to Q-values ``[batch, n_actions]``; the greedy
action is their argmax. Observations of a Dict/Tuple space (a structured array or a dict of
arrays, ``dqnlib.spaces``) become one input per entry, in the order the metadata's
``observation_entries`` lists (ONNX input names: the entry names); with an ``action_mask``
entry the exported Q-values of disallowed actions are -inf, so the argmax is a legal action.
Every export is loaded back and checked against the network before the function returns.

A recurrent network (``RecurrentQNetwork``) is exported as its step: inputs ``obs`` and
``state`` (``[batch, state_size]``, zeros at an episode's start), outputs ``q_values`` and
``state_out`` (feed it back as the next step's ``state``); the metadata's
``recurrent_state_size`` says the size.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.networks.branching import branch_counts
from dqnlib.networks.recurrent import is_recurrent
from dqnlib.spaces import MASK_KEY, as_tensors

META_FILE = "dqnlib.json"


@contextmanager
def _torchscript() -> Iterator[None]:
    """Silence torch's DeprecationWarnings for TorchScript: chosen here on purpose, because a
    TorchScript file is what ``torch::jit::load`` runs in C++ without Python."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


class ByEntry(nn.Module):
    """A network of Dict observations called with one tensor per entry (in ``names`` order),
    Q-values of actions its ``action_mask`` entry disallows set to -inf (a row allowing none
    is left as it is): what the exported files hold.

    Args:
        network: the network, called with a dict of the entries.
        names: the Dict observation's entry names, in the order of the call's tensors.
    """

    def __init__(self, network: nn.Module, names: list[str]) -> None:
        super().__init__()
        self.network, self.names = network, list(names)
        self.mask_index = self.names.index(MASK_KEY) if MASK_KEY in self.names else -1

    def forward(self, *entries: torch.Tensor) -> torch.Tensor:
        q_values = self.network(dict(zip(self.names, entries, strict=True)))
        if self.mask_index < 0:
            return q_values
        allowed = entries[self.mask_index] != 0
        allowed = allowed | ~allowed.any(dim=1, keepdim=True)
        return q_values.masked_fill(~allowed, float("-inf"))


class RecurrentStep(nn.Module):
    """A recurrent network's step as a module: ``(obs, state) -> (q_values, next_state)``,
    what the exported files of a recurrent network hold.

    Args:
        network: a recurrent Q-network (one with a ``step(obs, state)``).
    """

    def __init__(self, network: nn.Module) -> None:
        super().__init__()
        self.network = network

    def forward(self, obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of the network.

        Args:
            obs: a batch of observations.
            state: the recurrent state before the step.

        Returns:
            The Q-values and the state after the step.
        """
        return self.network.step(obs, state)


def _prepare(
    network: nn.Module, example_obs: Any
) -> tuple[nn.Module, tuple[torch.Tensor, ...], list[str] | None]:
    """The module to export, its example inputs, and the entry names (None: one tensor)."""
    obs = as_tensors(example_obs)
    if is_recurrent(network):
        if isinstance(obs, dict):
            raise ValueError("a recurrent network is exported for one observation tensor")
        state = torch.randn(obs.shape[0], network.state_size)  # any state: checked as given
        return RecurrentStep(network).eval(), (obs, state), None
    if isinstance(obs, dict):
        names = list(obs)
        return ByEntry(network, names).eval(), tuple(obs[n] for n in names), names
    if obs.ndim < 1:
        raise ValueError(
            f"example_obs must be a batch [batch, *observation_shape], got shape {tuple(obs.shape)}"
        )
    return network, (obs,), None


def _metadata(
    module: nn.Module,
    inputs: tuple[torch.Tensor, ...],
    names: list[str] | None,
    extra: dict[str, Any] | None,
) -> dict:
    try:
        with torch.no_grad():
            q_values = _outputs(module, inputs)[0]
    except (RuntimeError, IndexError, ValueError, TypeError) as err:
        raise ValueError(
            f"example_obs must be a batch [batch, *observation_shape] the network takes; "
            f"the network refused {[tuple(x.shape) for x in inputs]}: {err}"
        ) from None
    batch = inputs[0].shape[0]
    if q_values.ndim not in (2, 3) or q_values.shape[0] != batch:
        raise ValueError(
            "network must map [batch, ...] to [batch, n_actions] (or [batch, branches, "
            f"n_actions]), got {tuple(q_values.shape)}"
        )
    if names is None:
        described: dict[str, Any] = {
            "observation_shape": list(inputs[0].shape[1:]),
            "observation_dtype": _dtype_name(inputs[0]),
        }
    else:
        described = {
            "observation_entries": [
                {"name": n, "shape": list(x.shape[1:]), "dtype": _dtype_name(x)}
                for n, x in zip(names, inputs, strict=True)
            ],
            "masked": MASK_KEY in names,
        }
    if q_values.ndim == 3:  # branching: the real (finite) sub-actions per branch
        described["action_branches"] = branch_counts(q_values)
    if isinstance(module, RecurrentStep):
        described["recurrent_state_size"] = int(inputs[1].shape[1])
    return {**described, "n_actions": int(q_values.shape[-1]), **(extra or {})}


def _outputs(module: nn.Module, inputs: tuple[torch.Tensor, ...]) -> list[torch.Tensor]:
    """What ``module`` returns for ``inputs``, as a list (q-values first)."""
    out = module(*inputs)
    return list(out) if isinstance(out, (tuple, list)) else [out]


def _check_all(reference: list[torch.Tensor], exported: list[Any], what: str) -> None:
    """Every output the same (the q-values' greedy actions too; a recurrent one's state)."""
    _check_same(reference[0].numpy(), np.asarray(exported[0]), what)
    for ref, out in zip(reference[1:], exported[1:], strict=True):
        if not np.allclose(ref.numpy(), np.asarray(out), rtol=1e-4, atol=1e-5):
            raise RuntimeError(f"{what} gives another next state than the network")


def _dtype_name(x: torch.Tensor) -> str:
    return str(x.dtype).removeprefix("torch.")


def _check_same(reference: np.ndarray, exported: np.ndarray, what: str) -> None:
    if reference.shape != exported.shape or not np.allclose(
        reference, exported, rtol=1e-4, atol=1e-5, equal_nan=True
    ):
        raise RuntimeError(f"{what} gives other Q-values than the network; export is wrong")
    if not np.array_equal(reference.argmax(axis=-1), exported.argmax(axis=-1)):
        raise RuntimeError(f"{what} gives other greedy actions than the network")


def export_torchscript(
    network: nn.Module,
    example_obs: np.ndarray | torch.Tensor,
    path: str | Path,
    *,
    method: str = "trace",
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Write ``network`` as TorchScript to ``path``; return the path.

    Args:
        network: maps observations to Q-values (any ``nn.Module``, e.g. ``agent.q_network``).
        example_obs: a batch of real observations, used to trace and to check the export.
        path: the file to write.
        method: ``"trace"`` (any module; records the ops run on ``example_obs``) or
            ``"script"`` (compiles the Python code, keeping its branches).
        metadata: JSON-able extras stored beside the weights (e.g. the env id, action names);
            the observation shape and dtype and ``n_actions`` are always stored.
    """
    if method not in ("trace", "script"):
        raise ValueError(f"method must be 'trace' or 'script', got {method!r}")
    module, inputs, names = _prepare(network.eval(), example_obs)
    if names is not None and method == "script":
        raise ValueError(
            "method='script' takes a single observation tensor; a Dict/Tuple observation's "
            "network is exported with method='trace' (one input per entry)"
        )
    meta = _metadata(module, inputs, names, metadata)
    path = Path(path)
    with _torchscript(), torch.no_grad():
        traced = torch.jit.trace(module, inputs) if method == "trace" else torch.jit.script(module)
        torch.jit.save(traced, str(path), _extra_files={META_FILE: json.dumps(meta)})
    loaded, _ = load_torchscript(path)
    with torch.no_grad():
        _check_all(_outputs(module, inputs), _outputs(loaded, inputs), f"TorchScript {path}")
    return path


def load_torchscript(path: str | Path) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """Load a file written by ``export_torchscript``: the module (eval mode) and its metadata.

    Unsafe for files from elsewhere: PyTorch treats TorchScript archives as untrusted code
    (loading one can run what it holds). Load only files you exported yourself; for a model
    from anyone else use the ONNX export (``export_onnx``), which an ONNX runtime runs as data.

    Args:
        path: a file written by ``export_torchscript``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no TorchScript file at {path}")
    files = {META_FILE: ""}
    with _torchscript():
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=files)
    meta = json.loads(files[META_FILE]) if files[META_FILE] else {}
    return module.eval(), meta


def onnx_available() -> bool:
    """Whether the ``onnx`` package (needed to write ONNX files) is installed."""
    try:
        import onnx  # noqa: F401
    except ModuleNotFoundError:
        return False
    return True


def export_onnx(
    network: nn.Module,
    example_obs: np.ndarray | torch.Tensor,
    path: str | Path,
    *,
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Write ``network`` as ONNX (input ``obs``, or one input per entry named by the entry, for
    Dict/Tuple observations; output ``q_values``; any batch size).

    The file is checked with ``onnx.checker``, and, when ``onnxruntime`` is installed, run on
    ``example_obs`` and compared with the network. ``metadata`` goes into the model's
    ``metadata_props`` as JSON under the key ``dqnlib``.

    Args:
        network: maps observations to Q-values (any ``nn.Module``, e.g. ``agent.q_network``).
        example_obs: a batch of real observations, used to trace and to check the export.
        path: the file to write.
        metadata: JSON-able extras stored in the file (e.g. the env id, action names).

    Returns:
        The path written.
    """
    if not onnx_available():
        raise ModuleNotFoundError(
            "ONNX export needs the onnx package: pip install dqnlib[export]", name="onnx"
        )
    import onnx

    module, inputs, names = _prepare(network.eval(), example_obs)
    meta = _metadata(module, inputs, names, metadata)
    input_names = ["obs"] if names is None else names
    output_names = ["q_values"]
    if isinstance(module, RecurrentStep):
        input_names, output_names = ["obs", "state"], ["q_values", "state_out"]
    path = Path(path)
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript-based exporter
        torch.onnx.export(
            module,
            inputs,
            str(path),
            input_names=input_names,
            output_names=output_names,
            dynamic_axes={n: {0: "batch"} for n in [*input_names, *output_names]},
            dynamo=False,
        )
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = "dqnlib", json.dumps(meta)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    feed: Any = inputs[0].numpy()
    if names is not None or len(inputs) > 1:
        feed = {n: x.numpy() for n, x in zip(input_names, inputs, strict=True)}
    try:
        outputs = _run(path, feed, output_names)
    except ModuleNotFoundError:
        return path  # no runtime to check with; the checker passed
    with torch.no_grad():
        _check_all(_outputs(module, inputs), outputs, f"ONNX {path}")
    return path


def run_onnx(path: str | Path, obs: Any) -> np.ndarray:
    """Q-values of an exported ONNX network for a batch ``obs`` (an array; for Dict/Tuple
    observations a structured array or a dict of arrays by entry name; a recurrent network's
    file takes ``{"obs": ..., "state": ...}``; needs ``onnxruntime``).

    Args:
        path: a file written by ``export_onnx``.
        obs: the batch of observations.
    """
    return _run(path, obs, ["q_values"])[0]


def run_onnx_step(path: str | Path, obs: np.ndarray, state: np.ndarray) -> list[np.ndarray]:
    """A recurrent network's exported step: Q-values and the next state.

    Args:
        path: The ONNX file of a recurrent network.
        obs: Observations ``[batch, ...]``.
        state: States ``[batch, recurrent_state_size]`` (zeros at an episode's start).

    Returns:
        ``[q_values, next_state]``.
    """
    return _run(path, {"obs": obs, "state": state}, ["q_values", "state_out"])


def _run(path: str | Path, obs: Any, outputs: list[str]) -> list[np.ndarray]:
    try:
        import onnxruntime
    except ModuleNotFoundError as err:
        raise ModuleNotFoundError(
            "running ONNX files needs onnxruntime: pip install dqnlib[export]", name="onnxruntime"
        ) from err
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    if isinstance(obs, np.ndarray) and obs.dtype.names is not None:
        obs = {name: np.ascontiguousarray(obs[name]) for name in obs.dtype.names}
    feed = {n: np.asarray(v) for n, v in obs.items()} if isinstance(obs, dict) else {"obs": obs}
    return session.run(outputs, feed)
