"""Export a trained Q-network for use outside Python training code: TorchScript or ONNX.

TorchScript files load in any PyTorch (Python or C++ ``torch::jit::load``) without dqnlib;
ONNX files run in any ONNX runtime (needs the ``onnx`` package to write). Both map a batch of
observations ``[batch, *observation_shape]`` to Q-values ``[batch, n_actions]``; the greedy
action is their argmax. Every export is loaded back and checked against the network before the
function returns.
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

META_FILE = "dqnlib.json"


@contextmanager
def _torchscript() -> Iterator[None]:
    """Silence torch's DeprecationWarnings for TorchScript: chosen here on purpose, because a
    TorchScript file is what ``torch::jit::load`` runs in C++ without Python."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


def _example_tensor(example_obs: np.ndarray | torch.Tensor) -> torch.Tensor:
    obs = torch.as_tensor(np.asarray(example_obs))
    if obs.ndim < 2:
        raise ValueError(
            f"example_obs must be a batch [batch, *observation_shape], got shape {tuple(obs.shape)}"
        )
    return obs


def _metadata(network: nn.Module, obs: torch.Tensor, extra: dict[str, Any] | None) -> dict:
    with torch.no_grad():
        q_values = network(obs)
    if q_values.ndim != 2 or q_values.shape[0] != obs.shape[0]:
        raise ValueError(
            f"network must map [batch, ...] to [batch, n_actions], got {tuple(q_values.shape)}"
        )
    return {
        "observation_shape": list(obs.shape[1:]),
        "observation_dtype": str(obs.dtype).removeprefix("torch."),
        "n_actions": int(q_values.shape[1]),
        **(extra or {}),
    }


def _check_same(reference: np.ndarray, exported: np.ndarray, what: str) -> None:
    if reference.shape != exported.shape or not np.allclose(
        reference, exported, rtol=1e-4, atol=1e-5
    ):
        raise RuntimeError(f"{what} gives other Q-values than the network; export is wrong")
    if not np.array_equal(reference.argmax(axis=1), exported.argmax(axis=1)):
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
        method: ``"trace"`` (any module; records the ops run on ``example_obs``) or
            ``"script"`` (compiles the Python code, keeping its branches).
        metadata: JSON-able extras stored beside the weights (e.g. the env id, action names);
            the observation shape and dtype and ``n_actions`` are always stored.
    """
    if method not in ("trace", "script"):
        raise ValueError(f"method must be 'trace' or 'script', got {method!r}")
    obs = _example_tensor(example_obs)
    network = network.eval()
    meta = _metadata(network, obs, metadata)
    path = Path(path)
    with _torchscript(), torch.no_grad():
        module = torch.jit.trace(network, obs) if method == "trace" else torch.jit.script(network)
        torch.jit.save(module, str(path), _extra_files={META_FILE: json.dumps(meta)})
    loaded, _ = load_torchscript(path)
    with torch.no_grad():
        _check_same(network(obs).numpy(), loaded(obs).numpy(), f"TorchScript {path}")
    return path


def load_torchscript(path: str | Path) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """Load a file written by ``export_torchscript``: the module (eval mode) and its metadata.

    Unsafe for files from elsewhere: PyTorch treats TorchScript archives as untrusted code
    (loading one can run what it holds). Load only files you exported yourself; for a model
    from anyone else use the ONNX export (``export_onnx``), which an ONNX runtime runs as data.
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
    """Write ``network`` as ONNX (input ``obs``, output ``q_values``, any batch size).

    The file is checked with ``onnx.checker``, and, when ``onnxruntime`` is installed, run on
    ``example_obs`` and compared with the network. ``metadata`` goes into the model's
    ``metadata_props`` as JSON under the key ``dqnlib``.
    """
    if not onnx_available():
        raise ModuleNotFoundError(
            "ONNX export needs the onnx package: pip install dqnlib[export]", name="onnx"
        )
    import onnx

    obs = _example_tensor(example_obs)
    network = network.eval()
    meta = _metadata(network, obs, metadata)
    path = Path(path)
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript-based exporter
        torch.onnx.export(
            network,
            (obs,),
            str(path),
            input_names=["obs"],
            output_names=["q_values"],
            dynamic_axes={"obs": {0: "batch"}, "q_values": {0: "batch"}},
            dynamo=False,
        )
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = "dqnlib", json.dumps(meta)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    try:
        q_values = run_onnx(path, obs.numpy())
    except ModuleNotFoundError:
        return path  # no runtime to check with; the checker passed
    with torch.no_grad():
        _check_same(network(obs).numpy(), q_values, f"ONNX {path}")
    return path


def run_onnx(path: str | Path, obs: np.ndarray) -> np.ndarray:
    """Q-values of an exported ONNX network for a batch ``obs`` (needs ``onnxruntime``)."""
    try:
        import onnxruntime
    except ModuleNotFoundError as err:
        raise ModuleNotFoundError(
            "running ONNX files needs onnxruntime: pip install dqnlib[export]", name="onnxruntime"
        ) from err
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["q_values"], {"obs": np.asarray(obs)})[0]
