"""A recurrent network exported with its state: inputs obs and state, outputs q_values and
the next state, stepping as the network does."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from dqnlib.export import export_onnx, export_torchscript, load_torchscript, run_onnx_step
from dqnlib.networks import build_q_network

SPACE = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)


def recurrent(kind):
    torch.manual_seed(0)
    return build_q_network(SPACE, 2, hidden_sizes=(8,), recurrent=kind, recurrent_size=4)


def play(step, net, episodes):
    """Q-values of each step of ``episodes`` ([T, B, 3]) fed through ``step``."""
    state = np.zeros((episodes.shape[1], net.state_size), np.float32)
    out = []
    for obs in episodes:
        q, state = step(obs, state)
        out.append(np.asarray(q))
    return np.stack(out)


def torch_step(net):
    def step(obs, state):
        with torch.no_grad():
            q, new = net.step(torch.as_tensor(obs), torch.as_tensor(state))
        return q.numpy(), new.numpy()

    return step


@pytest.mark.parametrize("kind", ["lstm", "gru"])
@pytest.mark.parametrize("method", ["trace", "script"])
def test_torchscript_carries_the_state_as_the_network_does(tmp_path, kind, method):
    net = recurrent(kind)
    path = export_torchscript(net, np.random.rand(2, 3).astype(np.float32), tmp_path / "n.pt",
                              method=method)  # fmt: skip
    module, meta = load_torchscript(path)
    assert meta["recurrent_state_size"] == net.state_size
    episodes = np.random.rand(6, 5, 3).astype(np.float32)  # another batch size than traced

    def exported(obs, state):
        with torch.no_grad():
            q, new = module(torch.as_tensor(obs), torch.as_tensor(state))
        return q.numpy(), new.numpy()

    np.testing.assert_allclose(play(exported, net, episodes), play(torch_step(net), net, episodes),
                               atol=1e-5)  # fmt: skip


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_onnx_carries_the_state_as_the_network_does(tmp_path, kind):
    pytest.importorskip("onnxruntime")
    net = recurrent(kind)
    path = export_onnx(net, np.random.rand(2, 3).astype(np.float32), tmp_path / "n.onnx")
    episodes = np.random.rand(6, 4, 3).astype(np.float32)
    step = lambda obs, state: run_onnx_step(path, obs, state)  # noqa: E731
    np.testing.assert_allclose(play(step, net, episodes), play(torch_step(net), net, episodes),
                               atol=1e-5)  # fmt: skip
    # memory matters: the last step's Q-values depend on what came before
    assert not np.allclose(play(step, net, episodes)[-1], play(step, net, episodes[-1:])[0])
