"""The numpy acting path: the same Q-values and actions as torch, on live parameters."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from dqnlib.agents import DQNAgent
from dqnlib.evaluation import greedy_policy
from dqnlib.exploration import EpsilonGreedy
from dqnlib.networks import (
    CategoricalHead,
    DuelingHead,
    MLPTorso,
    QHead,
    QNetwork,
    QuantileHead,
    build_q_network,
)
from dqnlib.networks.numpy_forward import NUMPY_MAX_BATCH, ActingForward, NumpyForward
from dqnlib.replay import NStepInlet, ReplayBuffer, UniformSampler
from dqnlib.schedules import Constant

BOX = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)


def _networks():
    torch.manual_seed(0)
    yield "q", build_q_network(BOX, 3, hidden_sizes=(32, 32))
    yield "dueling", build_q_network(BOX, 3, hidden_sizes=(32, 32), dueling=True)
    yield (
        "dueling-max-streams",
        QNetwork(
            MLPTorso(4, (16,), activation=nn.Tanh), DuelingHead(16, 3, hidden=8, aggregator="max")
        ),
    )
    yield (
        "layer-norm-elu",
        QNetwork(
            MLPTorso(4, (16, 16), activation=nn.ELU, layer_norm=True, input_scale=[1, 2, 3, 4]),
            QHead(16, 3),
        ),
    )
    yield "leaky-silu", QNetwork(MLPTorso(4, (16,), activation=nn.LeakyReLU), QHead(16, 3))
    yield "silu-sigmoid", QNetwork(MLPTorso(4, (16, 16), activation=nn.SiLU), QHead(16, 3))
    yield (
        "c51-dueling",
        QNetwork(MLPTorso(4, (16,)), CategoricalHead(16, 3, atoms=11, dueling=True)),
    )
    yield "qr", QNetwork(MLPTorso(4, (16,)), QuantileHead(16, 3, quantiles=8))


@pytest.mark.parametrize(
    ("name", "network"), list(_networks()), ids=lambda v: v if isinstance(v, str) else ""
)
def test_numpy_q_values_match_torch(name, network):
    fast = NumpyForward.of(network)
    assert fast is not None, name
    for batch in (1, 2, 5, 8, 64):
        obs = np.random.default_rng(batch).standard_normal((batch, 4)).astype(np.float32) * 3
        with torch.no_grad():
            expected = network(torch.from_numpy(obs)).numpy()
        q = fast(obs)
        assert q.dtype == np.float32 and q.shape == (batch, 3) and q.flags.c_contiguous
        np.testing.assert_allclose(q, expected, rtol=1e-5, atol=1e-5)


def test_integer_and_image_like_inputs_are_cast_as_the_torso_casts_them():
    torch.manual_seed(1)
    network = QNetwork(MLPTorso(12, (16,)), QHead(16, 2))
    fast = NumpyForward.of(network)
    for obs in (np.arange(24, dtype=np.uint8).reshape(2, 2, 2, 3),
                np.arange(24, dtype=np.int64).reshape(2, 12),
                np.linspace(-1, 1, 24).reshape(2, 12)):  # fmt: skip
        with torch.no_grad():
            expected = network(torch.from_numpy(obs)).numpy()
        np.testing.assert_allclose(fast(obs), expected, rtol=1e-5, atol=1e-6)


def test_networks_without_a_numpy_rule_stay_on_torch():
    torch.manual_seed(0)
    noisy = build_q_network(BOX, 2, hidden_sizes=(8,), noisy=True)
    gelu = QNetwork(MLPTorso(4, (8,), activation=nn.GELU), QHead(8, 2))
    custom = nn.Sequential(nn.Linear(4, 2))
    image = build_q_network(gym.spaces.Box(0, 255, (4, 10, 10), np.uint8), 2)
    for network in (noisy, gelu, custom, image, build_q_network(BOX, 2).double()):
        assert NumpyForward.of(network) is None
    hooked = build_q_network(BOX, 2, hidden_sizes=(8,))
    hooked.head.register_forward_hook(lambda module, args, out: out * 0)
    assert NumpyForward.of(hooked) is None  # a hook must run, so torch runs it


def test_the_views_follow_optimizer_steps_and_load_state_dict():
    torch.manual_seed(0)
    network = build_q_network(BOX, 2, hidden_sizes=(16,))
    fast = NumpyForward.of(network)
    optimizer = torch.optim.Adam(network.parameters(), lr=0.1)
    obs = np.random.default_rng(0).standard_normal((5, 4)).astype(np.float32)
    before = fast(obs).copy()
    network(torch.from_numpy(obs)).sum().backward()
    optimizer.step()
    with torch.no_grad():
        np.testing.assert_allclose(fast(obs), network(torch.from_numpy(obs)).numpy(), atol=1e-6)
    assert not np.allclose(fast(obs), before)
    other = build_q_network(BOX, 2, hidden_sizes=(16,))
    network.load_state_dict(other.state_dict())
    with torch.no_grad():
        np.testing.assert_allclose(fast(obs), other(torch.from_numpy(obs)).numpy(), atol=1e-6)
    assert fast.current()
    network.double()  # every tensor replaced: the views are stale, and say so
    assert not fast.current()


def test_a_replaced_part_or_a_new_hook_makes_the_views_stale():
    torch.manual_seed(0)
    for change in (
        lambda net: setattr(net, "head", QHead(16, 2)),
        lambda net: setattr(net.head, "linear", nn.Linear(16, 2)),
        lambda net: setattr(net.torso.layers[0], "bias", nn.Parameter(torch.zeros(16))),
        lambda net: net.torso.layers.append(nn.Tanh()),
        lambda net: net.head.register_forward_hook(lambda module, args, out: out * 2),
    ):
        network = build_q_network(BOX, 2, hidden_sizes=(16,))
        forward = ActingForward()
        obs = np.ones((3, 4), np.float32)
        forward(network, obs)
        assert forward._fast.current()
        change(network)
        assert not forward._fast.current()
        with torch.no_grad():
            expected = network(torch.from_numpy(obs))
        torch.testing.assert_close(forward(network, obs), expected)  # rebuilt: the new network


def test_acting_forward_takes_numpy_only_where_it_applies():
    torch.manual_seed(0)
    network = build_q_network(BOX, 2, hidden_sizes=(16,))
    forward = ActingForward()
    calls = []
    small = np.ones((NUMPY_MAX_BATCH, 4), np.float32)
    large = np.ones((NUMPY_MAX_BATCH + 1, 4), np.float32)
    forward(network, small)
    fast = forward._fast
    assert fast is not None and fast.network is network
    run = fast._run
    fast._run = lambda obs: calls.append(len(obs)) or run(obs)
    q_small, q_large = forward(network, small), forward(network, large)
    assert calls == [NUMPY_MAX_BATCH]  # the larger batch went to torch
    torch.testing.assert_close(q_small, q_large[:-1])
    torch_only = ActingForward(numpy=False)
    torch.testing.assert_close(torch_only(network, small), q_small)
    assert torch_only._fast is None
    network.double()  # stale views noticed: no numpy rule for float64, so torch runs it
    with pytest.raises(RuntimeError, match="dtype"):  # (the torso casts inputs to float32)
        forward(network, small)
    assert forward._fast is None and calls == [NUMPY_MAX_BATCH]


def _agent(numpy_acting, seed=0):
    torch.manual_seed(seed)
    network = build_q_network(BOX, 2, hidden_sizes=(64, 64), dueling=True)
    replay = ReplayBuffer(500, BOX.shape, np.float32, sampler=UniformSampler(seed))
    exploration = EpsilonGreedy(Constant(0.3), seed=seed)
    return DQNAgent(network, 2, replay, exploration=exploration, batch_size=32,
                    numpy_acting=numpy_acting)  # fmt: skip


def test_an_agent_acts_the_same_with_and_without_numpy_through_training():
    """Same seed, same transitions: the numpy agent's actions, greedy and epsilon-greedy,
    equal the torch agent's before and after a hundred updates."""
    agents = [_agent(True), _agent(False)]
    assert agents[0].numpy_acting and not agents[1].numpy_acting
    rng = np.random.default_rng(3)
    for agent in agents:
        data, inlet = np.random.default_rng(1), NStepInlet(agent.replay)
        for _ in range(300):
            obs = data.standard_normal((1, 4)).astype(np.float32)
            inlet.add(obs, data.integers(0, 2, 1), data.standard_normal(1), obs + 0.1,
                      data.random(1) < 0.1, np.zeros(1, bool))  # fmt: skip
    for _round in range(3):
        obs = rng.standard_normal((8, 4)).astype(np.float32)
        actions = [agent.act(obs, 0) for agent in agents]
        np.testing.assert_array_equal(actions[0], actions[1])
        np.testing.assert_array_equal(agents[0].predict(obs), agents[1].predict(obs))
        with torch.no_grad():
            torch_greedy = agents[1].q_network(torch.from_numpy(obs)).argmax(1).numpy()
        np.testing.assert_array_equal(agents[0].predict(obs), torch_greedy)
        for agent in agents:
            for step in range(100):
                agent.update(step)
        for a, b in zip(
            agents[0].q_network.parameters(), agents[1].q_network.parameters(), strict=True
        ):
            torch.testing.assert_close(a, b)
    assert agents[0].actor._forward._fast is not None  # the numpy path did run


def test_the_evaluation_policy_uses_numpy_and_picks_the_torch_argmax():
    torch.manual_seed(0)
    network = build_q_network(BOX, 3, hidden_sizes=(16,))
    policy = greedy_policy(network)
    obs = np.random.default_rng(0).standard_normal((20, 4)).astype(np.float32)
    with torch.no_grad():
        expected = network(torch.from_numpy(obs)).argmax(1).numpy()
    np.testing.assert_array_equal(policy(obs), expected)


class SignTable(nn.Module):
    """No parameters at all: action 0 for a positive first feature, else 1."""

    def forward(self, x):
        return torch.stack([x[:, 0], -x[:, 0]], 1)


def test_the_evaluation_policy_takes_a_network_without_parameters():
    policy = greedy_policy(SignTable())
    np.testing.assert_array_equal(policy(np.array([[1.0], [-1.0]], np.float32)), [0, 1])
