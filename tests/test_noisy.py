"""NoisyLinear and how the agent resamples its noise."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.agents import DQNAgent
from dqnlib.networks import NoisyLinear, build_q_network, noisy_layers
from dqnlib.update_rule import TensorBatch


def noise_of(layers):
    return [(m.noise_in.clone(), m.noise_out.clone()) for m in layers]


def same_noise(a, b):
    pairs = zip(a, b, strict=True)
    return all(torch.equal(x[0], y[0]) and torch.equal(x[1], y[1]) for x, y in pairs)


def f(x):
    return x.sign() * x.abs().sqrt()


def test_eval_mode_uses_mean_weights():
    """eval: y = x W_mu^T + b_mu, whatever the noise."""
    torch.manual_seed(0)
    layer = NoisyLinear(3, 2).eval()
    x = torch.randn(4, 3)
    torch.testing.assert_close(layer(x), F.linear(x, layer.weight_mu, layer.bias_mu))


def test_train_mode_formula_by_hand():
    """Set mu, sigma and noise by hand: W = mu + sigma * outer(e_out, e_in), b = mu + s*e_out.

    W_mu = [[1, 0]], sigma 0.5, e_in = [1, -2], e_out = [2] -> W = [[1 + 1, 0 - 2]] = [[2, -2]],
    b = 0.5 + 0.5 * 2 = 1.5. x = [3, 1] -> 6 - 2 + 1.5 = 5.5."""
    layer = NoisyLinear(2, 1).train()
    with torch.no_grad():
        layer.weight_mu.copy_(torch.tensor([[1.0, 0.0]]))
        layer.weight_sigma.fill_(0.5)
        layer.bias_mu.fill_(0.5)
        layer.bias_sigma.fill_(0.5)
        layer.noise_in.copy_(torch.tensor([1.0, -2.0]))
        layer.noise_out.copy_(torch.tensor([2.0]))
    torch.testing.assert_close(layer(torch.tensor([[3.0, 1.0]])), torch.tensor([[5.5]]))


def test_train_mode_matches_formula_with_current_buffers():
    """Any sample: y = (mu + sigma * e_out e_in^T) x + mu_b + sigma_b e_out."""
    torch.manual_seed(1)
    layer = NoisyLinear(5, 3).train()
    x = torch.randn(2, 5)
    weight = layer.weight_mu + layer.weight_sigma * torch.outer(layer.noise_out, layer.noise_in)
    bias = layer.bias_mu + layer.bias_sigma * layer.noise_out
    torch.testing.assert_close(layer(x), x @ weight.T + bias)


def test_noise_is_the_scaled_factorisation():
    """resample_noise draws f(eps) = sign(eps) sqrt|eps| of randn, in order e_in then e_out."""
    layer = NoisyLinear(4, 3)
    torch.manual_seed(5)
    layer.resample_noise()
    torch.manual_seed(5)
    e_in, e_out = torch.randn(4), torch.randn(3)
    torch.testing.assert_close(layer.noise_in, f(e_in))
    torch.testing.assert_close(layer.noise_out, f(e_out))


def test_resample_changes_train_output_only():
    """New noise changes the train-mode output; eval output stays the mean one."""
    torch.manual_seed(2)
    layer = NoisyLinear(4, 3)
    x = torch.randn(2, 4)
    before_train, before_eval = layer.train()(x), layer.eval()(x)
    layer.resample_noise()
    assert not torch.allclose(layer.train()(x), before_train)
    torch.testing.assert_close(layer.eval()(x), before_eval)


@settings(max_examples=50, deadline=None)
@given(
    n_in=st.integers(1, 40), n_out=st.integers(1, 10), sigma0=st.floats(0, 2), seed=st.integers(0)
)
def test_init_ranges(n_in, n_out, sigma0, seed):
    """mu in +-1/sqrt(in), sigma = sigma0/sqrt(in) for weights and biases."""
    torch.manual_seed(seed % 2**32)
    layer = NoisyLinear(n_in, n_out, sigma0=sigma0)
    bound = 1.0 / math.sqrt(n_in)
    assert layer.weight_mu.abs().max().item() <= bound
    assert layer.bias_mu.abs().max().item() <= bound
    sigma = sigma0 / math.sqrt(n_in)
    torch.testing.assert_close(layer.weight_sigma, torch.full((n_out, n_in), sigma))
    torch.testing.assert_close(layer.bias_sigma, torch.full((n_out,), sigma))
    assert layer.noise_in.shape == (n_in,) and layer.noise_out.shape == (n_out,)


def test_seeded_resampling_is_reproducible():
    """Same seed -> same noise; the next draw differs."""
    layer = NoisyLinear(6, 2)
    torch.manual_seed(9)
    layer.resample_noise()
    first = (layer.noise_in.clone(), layer.noise_out.clone())
    layer.resample_noise()
    assert not torch.equal(layer.noise_in, first[0])
    torch.manual_seed(9)
    layer.resample_noise()
    assert torch.equal(layer.noise_in, first[0]) and torch.equal(layer.noise_out, first[1])


def test_state_dict_restores_the_noise():
    """The noise buffers are in the state_dict: a loaded layer gives the same train output."""
    torch.manual_seed(3)
    layer, other = NoisyLinear(4, 2), NoisyLinear(4, 2)
    state = layer.state_dict()
    assert {"noise_in", "noise_out"} <= set(state)
    other.load_state_dict(state)
    x = torch.randn(3, 4)
    torch.testing.assert_close(other.train()(x), layer.train()(x))


def test_rejects_bad_arguments():
    """Sizes must be positive and sigma0 a finite number >= 0."""
    for args in ((0, 2), (2, 0), (2, 2, -0.1), (2, 2, float("nan"))):
        with pytest.raises(ValueError):
            NoisyLinear(*args)


# ------------------------------------------------------------------ agent
def make_agent():
    torch.manual_seed(0)
    net = build_q_network(gym.spaces.Box(-1, 1, (4,)), 2, noisy=True, hidden_sizes=(8,))
    return DQNAgent(net, 2, None)


OBS = np.linspace(-1, 1, 12, dtype=np.float32).reshape(3, 4)


def test_network_has_noisy_layers():
    """noisy=True builds NoisyLinear layers, found by noisy_layers."""
    layers = noisy_layers(make_agent().q_network)
    assert layers and all(isinstance(m, NoisyLinear) for m in layers)


def test_act_resamples_online_noise_per_call():
    """Each act() draws new noise and acts greedily on the sample now in the buffers."""
    agent = make_agent()
    layers = noisy_layers(agent.q_network)
    start = noise_of(layers)
    actions = agent.act(OBS, 0)
    after_first = noise_of(layers)
    assert not same_noise(start, after_first)
    with torch.no_grad():
        q = agent.q_network.train()(torch.as_tensor(OBS))
    np.testing.assert_array_equal(actions, q.argmax(1).numpy())
    agent.act(OBS, 1)
    assert not same_noise(after_first, noise_of(layers))


def test_predict_keeps_noise_and_is_deterministic():
    """predict() draws nothing and acts on the mean weights."""
    agent = make_agent()
    agent.act(OBS, 0)
    layers = noisy_layers(agent.q_network)
    before = noise_of(layers)
    first, second = agent.predict(OBS), agent.predict(OBS)
    np.testing.assert_array_equal(first, second)
    assert same_noise(before, noise_of(layers))
    with torch.no_grad():
        q = agent.q_network.eval()(torch.as_tensor(OBS))
    np.testing.assert_array_equal(first, q.argmax(1).numpy())


def test_learn_resamples_online_and_target_independently():
    """After learn(): both networks hold new noise, and the target's differs from the online's."""
    agent = make_agent()
    online, target = noisy_layers(agent.q_network), noisy_layers(agent.target_network)
    assert same_noise(noise_of(online), noise_of(target))  # the target starts as a copy
    before_online, before_target = noise_of(online), noise_of(target)
    obs, next_obs = torch.as_tensor(OBS), torch.as_tensor(OBS[::-1].copy())
    reward, discount = torch.tensor([1.0, 0.0, 1.0]), torch.tensor([0.9, 0.9, 0.0])
    batch = TensorBatch(obs, torch.tensor([0, 1, 0]), reward, discount, next_obs)
    agent.learn(batch)
    assert not same_noise(before_online, noise_of(online))
    assert not same_noise(before_target, noise_of(target))
    assert not same_noise(noise_of(online), noise_of(target))


def test_with_epsilon_zero_the_noise_alone_varies_the_actions():
    """The same observation, 200 acting steps, epsilon 0: a noisy network picks more than one
    action (exploration), the same network without noise always the same one."""
    from dqnlib.exploration import EpsilonGreedy
    from dqnlib.schedules import Linear

    obs = np.zeros((1, 4), dtype=np.float32)
    picked = {}
    for noisy in (True, False):
        torch.manual_seed(3)
        net = build_q_network(gym.spaces.Box(-1, 1, (4,)), 2, noisy=noisy, hidden_sizes=(8,))
        greedy = EpsilonGreedy(Linear(0.0, 0.0, 1), seed=0)
        agent = DQNAgent(net, 2, exploration=greedy)
        picked[noisy] = {int(agent.act(obs, step)[0]) for step in range(200)}
    assert picked[True] == {0, 1} and len(picked[False]) == 1
