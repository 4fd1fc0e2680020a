import json

import numpy as np
import pytest
import torch

from dqnlib.exploration import EpsilonGreedy, RandomEpisodes, epsilon_greedy, greedy
from dqnlib.schedules import Constant, Linear


def random_q(n: int, a: int, seed: int = 0) -> torch.Tensor:
    return torch.randn(n, a, generator=torch.Generator().manual_seed(seed))


def test_greedy_is_row_argmax():
    q = torch.tensor([[0.0, 2.0, 1.0], [5.0, -1.0, 0.0]])
    actions = greedy(q)
    assert actions.dtype == np.int64
    np.testing.assert_array_equal(actions, [1, 0])


def test_epsilon_zero_is_greedy():
    q = random_q(1000, 5)
    actions = epsilon_greedy(q, 0.0, np.random.default_rng(0))
    np.testing.assert_array_equal(actions, q.argmax(dim=1).numpy())


def test_epsilon_one_is_uniform():
    # All greedy actions are 0; with epsilon 1 each action must still appear ~1/4 of the time.
    q = torch.zeros(40_000, 4)
    q[:, 0] = 1.0
    actions = epsilon_greedy(q, 1.0, np.random.default_rng(123))
    freq = np.bincount(actions, minlength=4) / len(actions)
    # std of each frequency is sqrt(0.25 * 0.75 / 40000) ~= 0.0022; tolerance ~4.5 std.
    np.testing.assert_allclose(freq, 0.25, atol=0.01)


def test_intermediate_epsilon_mixes():
    q = torch.zeros(40_000, 2)
    q[:, 1] = 1.0
    actions = epsilon_greedy(q, 0.3, np.random.default_rng(7))
    # P(greedy) = 0.7 + 0.3 / 2; std ~0.0018.
    assert np.mean(actions == 1) == pytest.approx(0.85, abs=0.01)


def test_per_env_epsilon_array():
    q = torch.zeros(20_000, 2)
    q[:, 1] = 1.0
    eps = np.where(np.arange(20_000) % 2 == 0, 0.0, 1.0)
    actions = epsilon_greedy(q, eps, np.random.default_rng(1))
    assert np.all(actions[::2] == 1)
    assert np.mean(actions[1::2] == 0) == pytest.approx(0.5, abs=0.02)


@pytest.mark.parametrize("eps", [-0.1, 1.5, np.array([0.5, 1.2])])
def test_epsilon_out_of_range_rejected(eps):
    with pytest.raises(ValueError, match="epsilon"):
        epsilon_greedy(torch.zeros(2, 3), eps, np.random.default_rng(0))


def test_q_values_must_be_2d():
    with pytest.raises(ValueError, match="q_values"):
        greedy(torch.zeros(3))


def test_random_episodes_fire_at_every_kth_episode():
    rule = RandomEpisodes(3)
    assert [i for i in range(10) if rule.is_random(i)] == [2, 5, 8]
    np.testing.assert_array_equal(rule.mask(np.arange(10)), [rule.is_random(i) for i in range(10)])
    assert all(RandomEpisodes(1).is_random(i) for i in range(5))


@pytest.mark.parametrize("every", [0, -2, 2.5, True])
def test_random_episodes_validation(every):
    with pytest.raises(ValueError, match="every"):
        RandomEpisodes(every)


def test_select_follows_schedule():
    explorer = EpsilonGreedy(Linear(1.0, 0.0, duration=100), seed=0)
    assert explorer.epsilon(0) == 1.0
    assert explorer.epsilon(50) == pytest.approx(0.5)
    q = random_q(500, 4)
    np.testing.assert_array_equal(explorer.select(q, 100), q.argmax(dim=1).numpy())
    assert np.mean(explorer.select(q, 0) == q.argmax(dim=1).numpy()) < 0.5


def test_random_env_mask_forces_random_actions():
    explorer = EpsilonGreedy(Constant(0.0), seed=3, random_episodes=RandomEpisodes(2))
    n = 20_000
    q = torch.zeros(n, 2)
    q[:, 1] = 1.0
    mask = explorer.random_env_mask(np.arange(n))  # odd episode indexes are random
    np.testing.assert_array_equal(mask, np.arange(n) % 2 == 1)
    actions = explorer.select(q, 0, mask)
    assert np.all(actions[~mask] == 1)
    assert np.mean(actions[mask] == 0) == pytest.approx(0.5, abs=0.02)
    assert EpsilonGreedy(Constant(0.0)).random_env_mask(np.arange(3)) is None


def test_same_seed_same_actions():
    q = random_q(64, 6)
    a = EpsilonGreedy(Constant(0.5), seed=11)
    b = EpsilonGreedy(Constant(0.5), seed=11)
    np.testing.assert_array_equal(a.select(q, 0), b.select(q, 0))


def test_state_round_trip_reproduces_draws():
    q = random_q(64, 6)
    explorer = EpsilonGreedy(Constant(0.5), seed=5)
    explorer.select(q, 0)
    state = json.loads(json.dumps(explorer.state_dict()))  # JSON-able
    first = [explorer.select(q, step) for step in range(5)]
    other = EpsilonGreedy(Constant(0.5), seed=999)
    other.load_state_dict(state)
    explorer.load_state_dict(state)
    for step, expected in enumerate(first):
        np.testing.assert_array_equal(other.select(q, step), expected)
        np.testing.assert_array_equal(explorer.select(q, step), expected)
    assert not all(np.array_equal(first[0], f) for f in first[1:])  # draws do vary


def test_generator_accepted_as_seed():
    rng = np.random.default_rng(2)
    explorer = EpsilonGreedy(Constant(1.0), seed=rng)
    assert explorer.rng is rng
    with pytest.raises(TypeError, match="schedule"):
        EpsilonGreedy(0.1)


@pytest.mark.parametrize("eps", [0.0, 0.3, 1.0, np.array([1.0, 0.0, 1.0])])
def test_lazy_q_values_give_the_same_actions_and_draws(eps):
    q = random_q(3, 4)
    calls = []

    def q_fn():
        calls.append(1)
        return q

    eager_rng, lazy_rng = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(50):
        eager = epsilon_greedy(q, eps, eager_rng)
        lazy = epsilon_greedy(q_fn, eps, lazy_rng, shape=(3, 4))
        np.testing.assert_array_equal(eager, lazy)
    assert eager_rng.random() == lazy_rng.random()
    if np.all(np.asarray(eps) == 1.0):
        assert not calls  # every env explored every step: the network never ran
    elif np.all(np.asarray(eps) == 0.0):
        assert len(calls) == 50
    with pytest.raises(ValueError, match="shape"):
        epsilon_greedy(q_fn, 0.5, lazy_rng)
    with pytest.raises(ValueError, match="n_envs, n_actions"):
        epsilon_greedy(torch.zeros(3), 1.0, lazy_rng)  # a wrong shape still fails when random


def test_agent_skips_the_network_on_all_random_steps():
    from dqnlib.agents import DQNAgent
    from dqnlib.schedules import Constant

    net = torch.nn.Linear(4, 2)  # any module stands in for a Q-network
    forwards = []
    net.register_forward_hook(lambda *a: forwards.append(1))
    obs = np.zeros((2, 4), dtype=np.float32)
    agent = DQNAgent(net, 2, replay=None, exploration=EpsilonGreedy(Constant(1.0), seed=0))
    agent.act(obs, 0)
    assert forwards == []
    agent.exploration = EpsilonGreedy(Constant(0.0), seed=0)
    np.testing.assert_array_equal(agent.act(obs, 0), agent.predict(obs))
    assert len(forwards) == 2


@pytest.mark.parametrize("eps", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("masked", [False, True])
def test_one_env_acts_and_draws_as_a_batch_of_one(eps, masked):
    # One env with a float epsilon takes a path without arrays; it must pick the actions and
    # advance the rng exactly as the array path does (epsilon given per env).
    mask = np.array([[False, True, False, True]]) if masked else None
    one_rng, array_rng = np.random.default_rng(11), np.random.default_rng(11)
    chosen = []
    for seed in range(300):
        q = random_q(1, 4, seed)
        one = epsilon_greedy(q, eps, one_rng, mask=mask)
        batch = epsilon_greedy(q, np.array([eps]), array_rng, mask=mask)
        np.testing.assert_array_equal(one, batch)
        assert one.shape == (1,) and one.dtype == np.int64
        chosen.append(int(one[0]))
    assert one_rng.random() == array_rng.random()
    if masked:
        assert set(chosen) <= {1, 3}
    if eps == 0.3:
        assert len(set(chosen)) == (2 if masked else 4)
