"""The recurrent torso: LSTM and GRU cores under every head, stepping equals unrolling, the
burn-in cut, and the config that builds it."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from dqnlib.config import Config, ConfigError, config_from_dict
from dqnlib.networks import build_q_network
from dqnlib.networks.recurrent import RecurrentCore, RecurrentQNetwork

SPACE = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
HEADS = [
    ("q", {}, {}),
    ("q", {}, {"dueling": True}),
    ("categorical", {"atoms": 5, "v_min": -1.0, "v_max": 1.0}, {}),
    ("quantile", {"quantiles": 4}, {}),
    ("implicit_quantile", {"embedding": 8, "acting_samples": 4}, {}),
    ("q", {}, {"noisy": True}),
]


def network(kind="lstm", head="q", head_args=None, **extra):
    torch.manual_seed(0)
    return build_q_network(
        SPACE, 2, hidden_sizes=(8,), recurrent=kind, recurrent_size=6, head=head,
        head_args=head_args, **extra,
    )  # fmt: skip


@pytest.mark.parametrize("kind", ["lstm", "gru"])
@pytest.mark.parametrize(("head", "head_args", "extra"), HEADS)
def test_every_head_composes_with_each_core(kind, head, head_args, extra):
    net = network(kind, head, head_args, **extra).eval()
    assert isinstance(net, RecurrentQNetwork)
    assert net.state_size == (12 if kind == "lstm" else 6)
    obs = torch.rand(4, 3)
    q, state = net.step(obs, net.initial_state(4))
    assert q.shape == (4, 2) and state.shape == (4, net.state_size)
    assert not torch.equal(state, torch.zeros_like(state))
    outputs = net.unroll(torch.rand(4, 5, 3), net.initial_state(4))
    assert outputs.shape == (4, 5, 6)
    if head != "implicit_quantile":  # IQN's forward draws its own fractions
        torch.testing.assert_close(net(obs), q)  # forward: one step from the zero state


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_unrolling_equals_stepping_one_step_at_a_time(kind):
    net = network(kind)
    obs, start = torch.rand(3, 7, 3), torch.rand(3, net.state_size)
    unrolled = net.unroll(obs, start)
    state = start
    for t in range(7):
        _, state = net.step(obs[:, t], state)
        torch.testing.assert_close(unrolled[:, t], net.core.output(state))


def test_the_cut_stops_the_gradient_into_the_burn_in():
    net = network("lstm")
    obs = torch.rand(2, 6, 3, requires_grad=True)
    outputs = net.unroll(obs, net.initial_state(2), detach_at=torch.tensor([3, 0]))
    outputs[:, 3:].sum().backward()
    grad = obs.grad.abs().sum(dim=2)
    assert torch.all(grad[0, :3] == 0)  # sequence 0: steps 0-2 only warm the state
    assert torch.all(grad[0, 3:] > 0)
    assert torch.all(grad[1] > 0)  # sequence 1: cut before step 0, nothing burnt in


def test_a_stored_state_changes_what_the_core_outputs():
    net = network("gru")
    obs = torch.rand(1, 4, 3)
    zero = net.unroll(obs, net.initial_state(1))
    stored = net.unroll(obs, torch.ones(1, net.state_size))
    assert not torch.allclose(zero, stored)


def test_core_refuses_unknown_kinds_and_sizes():
    with pytest.raises(ValueError, match="recurrent must be one of"):
        RecurrentCore("rnn", 4, 4)
    with pytest.raises(ValueError, match="recurrent_size"):
        RecurrentCore("lstm", 4, 0)


def test_config_json_shows_the_recurrent_torso():
    config = config_from_dict({"network": {"recurrent": "gru", "recurrent_size": 32}})
    assert config.to_dict()["network"]["recurrent"] == "gru"
    assert config.to_dict()["network"]["recurrent_size"] == 32
    assert Config().to_dict()["network"]["recurrent"] is None
    with pytest.raises(ConfigError, match=r"network\.recurrent"):
        config_from_dict({"network": {"recurrent": "rnn"}})


@pytest.mark.parametrize(
    ("extra", "key"),
    [
        ({"distributed": {"actors": 2}, "replay": {"partitions": [{}]}}, "replay.partitions"),
        ({"sequence": {"length": 4, "overlap": 4}}, "sequence.overlap"),
    ],
)
def test_what_recurrent_learning_cannot_do_yet_is_refused_naming_the_key(extra, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        config_from_dict({"network": {"recurrent": "lstm"}, **extra})


@pytest.mark.parametrize("kind", ["lstm", "gru"])
@pytest.mark.parametrize(("head", "head_args", "extra"), HEADS)
def test_the_numpy_step_computes_what_torch_does(kind, head, head_args, extra):
    from dqnlib.networks.numpy_recurrent import NumpyRecurrentStep

    net = network(kind, head, head_args, **extra)
    fast = NumpyRecurrentStep.of(net)
    if head == "implicit_quantile" or extra.get("noisy"):
        assert fast is None  # no numpy rule: acting stays on torch
        return
    obs, state = np.random.rand(5, 3).astype(np.float32), np.random.randn(5, net.state_size)
    q, new = fast.step(obs, state.astype(np.float32))
    with torch.no_grad():
        q_torch, new_torch = net.step(torch.as_tensor(obs), torch.as_tensor(state).float())
    np.testing.assert_allclose(q, q_torch.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(new, new_torch.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(fast(obs), net(torch.as_tensor(obs)).detach(), atol=1e-5)
    with torch.no_grad():
        net.core.cell.weight_hh.mul_(2.0)  # an optimizer step: the views see it
    q_after, _ = fast.step(obs, state.astype(np.float32))
    with torch.no_grad():
        q_torch, _ = net.step(torch.as_tensor(obs), torch.as_tensor(state).float())
    np.testing.assert_allclose(q_after, q_torch.numpy(), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_the_numpy_step_in_place_follows_torch_across_batches_and_weight_writes(kind):
    from dqnlib.networks.numpy_recurrent import NumpyRecurrentStep

    net, other = network(kind), network(kind)
    torch.nn.init.normal_(other.core.cell.bias_hh)  # another network's weights to load
    fast = NumpyRecurrentStep.of(net)
    rng = np.random.default_rng(0)
    # fused Adam (the learner's) writes in place without bumping the version counters
    optimizer = torch.optim.Adam(net.parameters(), lr=0.5, fused=True)
    for batch, change in [(3, None), (3, "adam"), (1, "load"), (4, "copy"), (1, "adam")]:
        if change == "adam":  # an optimizer step writes every parameter in place
            optimizer.zero_grad()
            net(torch.rand(2, 3)).sum().backward()
            optimizer.step()
        elif change == "load":
            net.load_state_dict(other.state_dict())
        elif change == "copy":
            with torch.no_grad():
                net.core.cell.bias_ih.copy_(torch.rand(net.core.cell.bias_ih.shape))
        obs = rng.random((batch, 3), np.float32)
        state = rng.standard_normal((batch, net.state_size)).astype(np.float32)
        start = state.copy()
        with torch.no_grad():
            q_torch, new_torch = net.step(torch.as_tensor(obs), torch.as_tensor(start))
        q = fast.step_(obs, state)  # `state` advanced in place
        np.testing.assert_allclose(q, q_torch.numpy(), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(state, new_torch.numpy(), rtol=1e-5, atol=1e-5)
        kept = start.copy()
        fast.step(obs, start)
        assert np.array_equal(start, kept)  # `step` leaves its input as it was


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_cuts_change_the_gradients_not_the_outputs(kind):
    net = network(kind)
    obs, start = torch.rand(4, 5, 3), torch.rand(4, net.state_size)
    whole = net.unroll(obs, start)  # no cut: one fused kernel
    cut = net.unroll(obs, start, detach_at=torch.tensor([2, 0, 5, 2]))  # three groups
    torch.testing.assert_close(whole, cut)
