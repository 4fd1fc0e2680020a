"""Exporting Q-networks: TorchScript and ONNX files give the network's Q-values and actions."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from dqnlib.export import (
    export_onnx,
    export_torchscript,
    load_torchscript,
    onnx_available,
    run_onnx,
)
from dqnlib.networks import build_q_network

VECTOR = gym.spaces.Box(-np.inf, np.inf, (32,), np.float32)
IMAGE = gym.spaces.Box(0, 255, (10, 10, 4), np.uint8)


def _network(space, dueling=True):
    torch.manual_seed(0)
    return build_q_network(space, 9, hidden_sizes=(64, 64), dueling=dueling)


def _observations(space, n, seed):
    rng = np.random.default_rng(seed)
    if space.dtype == np.uint8:
        return rng.integers(0, 256, size=(n, *space.shape), dtype=np.uint8)
    return rng.normal(0.0, 0.3, size=(n, *space.shape)).astype(np.float32)


@pytest.mark.parametrize("space", [VECTOR, IMAGE], ids=["vector", "image"])
@pytest.mark.parametrize("method", ["trace", "script"])
def test_torchscript_round_trip_gives_the_same_actions_for_new_batches(tmp_path, space, method):
    net = _network(space)
    path = export_torchscript(
        net, _observations(space, 8, 0), tmp_path / "q.pt", method=method,
        metadata={"env_id": "dqnlib/Pick-v1"},
    )  # fmt: skip
    module, meta = load_torchscript(path)
    obs = _observations(space, 257, 1)  # another batch size than the example's
    with torch.no_grad():
        expected = net(torch.as_tensor(obs))
        got = module(torch.as_tensor(obs))
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-6)
    assert np.array_equal(got.argmax(1).numpy(), expected.argmax(1).numpy())
    assert len(np.unique(expected.argmax(1).numpy())) > 1  # the check compares real choices
    assert meta == {
        "observation_shape": list(space.shape),
        "observation_dtype": str(space.dtype),
        "n_actions": 9,
        "env_id": "dqnlib/Pick-v1",
    }


def test_torchscript_file_runs_with_torch_alone(tmp_path):
    net = _network(VECTOR, dueling=False)
    obs = _observations(VECTOR, 5, 2)
    path = export_torchscript(net, obs, tmp_path / "q.pt")
    np.save(tmp_path / "obs.npy", obs)
    code = (
        "import sys, numpy as np, torch\n"
        f"m = torch.jit.load({str(path)!r})\n"
        f"obs = torch.as_tensor(np.load({str(tmp_path / 'obs.npy')!r}))\n"
        "print(' '.join(map(str, m(obs).argmax(1).tolist())))\n"
        "assert not any(name.startswith('dqnlib') for name in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    with torch.no_grad():
        expected = net(torch.as_tensor(obs)).argmax(1).tolist()
    assert out.stdout.split() == [str(a) for a in expected]


class _BatchDependent(nn.Module):
    """Q-values that depend on the batch through a Python branch, which tracing freezes."""

    def __init__(self) -> None:
        super().__init__()
        self.linear = nn.Linear(3, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[0] > 4:
            return -self.linear(x)
        return self.linear(x)


def test_trace_records_only_the_branch_taken_but_script_keeps_both(tmp_path):
    torch.manual_seed(0)
    net = _BatchDependent()
    small = torch.randn(2, 3)
    big = torch.randn(6, 3)
    traced, _ = load_torchscript(export_torchscript(net, small, tmp_path / "t.pt"))
    scripted, _ = load_torchscript(
        export_torchscript(net, small, tmp_path / "s.pt", method="script")
    )
    with torch.no_grad():
        torch.testing.assert_close(scripted(big), net(big))
        torch.testing.assert_close(traced(big), -net(big))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"example_obs": np.zeros(32, np.float32)}, "example_obs"),
        ({"method": "compile"}, "method"),
    ],
)
def test_bad_arguments_raise_naming_them(tmp_path, kwargs, name):
    args = {"network": _network(VECTOR), "example_obs": np.zeros((2, 32), np.float32)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        export_torchscript(path=tmp_path / "q.pt", **args)


def test_a_module_that_is_not_a_q_network_is_refused(tmp_path):
    with pytest.raises(ValueError, match="n_actions"):
        export_torchscript(nn.Flatten(0), np.zeros((2, 3), np.float32), tmp_path / "q.pt")


def test_loading_a_missing_file_raises():
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_torchscript("nowhere/q.pt")


@pytest.mark.skipif(not onnx_available(), reason="onnx not installed")
@pytest.mark.parametrize("space", [VECTOR, IMAGE], ids=["vector", "image"])
def test_onnx_round_trip_gives_the_same_actions(tmp_path, space):
    pytest.importorskip("onnxruntime")
    import onnx

    net = _network(space)
    path = export_onnx(net, _observations(space, 4, 0), tmp_path / "q.onnx", metadata={"a": 1})
    obs = _observations(space, 100, 3)
    q_values = run_onnx(path, obs)
    with torch.no_grad():
        expected = net(torch.as_tensor(obs)).numpy()
    np.testing.assert_allclose(q_values, expected, rtol=1e-4, atol=1e-5)
    assert np.array_equal(q_values.argmax(1), expected.argmax(1))
    props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert '"a": 1' in props["dqnlib"] and '"n_actions": 9' in props["dqnlib"]


def test_onnx_without_the_package_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnx", None)  # import onnx now raises
    with pytest.raises(ModuleNotFoundError, match=r"pip install dqnlib\[export\]"):
        export_onnx(_network(VECTOR), np.zeros((2, 32), np.float32), tmp_path / "q.onnx")
