"""Uniform and prioritized samplers: frequencies, weights by hand, stratification, state."""

import numpy as np
import pytest

from dqnlib.replay import PrioritizedSampler, Sampler, UniformSampler
from dqnlib.schedules import Linear


def test_samplers_follow_the_protocol():
    assert isinstance(UniformSampler(0), Sampler)
    assert isinstance(PrioritizedSampler(seed=0), Sampler)


def test_uniform_indices_cover_range_evenly_with_unit_weights():
    indices, weights = UniformSampler(0).sample(5, 50_000, 0)
    assert indices.dtype == np.int64 and weights.dtype == np.float32
    assert indices.min() == 0 and indices.max() == 4
    assert np.allclose(np.bincount(indices) / 50_000, 0.2, atol=0.01)
    assert np.all(weights == 1.0)


def test_uniform_draw_with_per_item_bounds():
    bounds = np.array([1, 1, 3, 1000])
    draws = np.stack([UniformSampler(s).draw(bounds, 4) for s in range(200)])
    assert np.all(draws[:, :2] == 0)
    assert set(draws[:, 2].tolist()) == {0, 1, 2}
    assert draws[:, 3].max() < 1000


def prioritized(priorities, alpha, beta, seed=0):
    sampler = PrioritizedSampler(alpha=alpha, beta=beta, eps=0.0, seed=seed)
    sampler.on_add(np.arange(len(priorities)))
    sampler.update_priorities(np.arange(len(priorities)), np.array(priorities, float))
    return sampler


def test_prioritized_frequencies_match_p_to_the_alpha():
    sampler = prioritized([1.0, 2.0, 3.0, 4.0], alpha=0.5, beta=0.0)
    counts = np.zeros(4)
    for _ in range(400):
        indices, _ = sampler.sample(4, 250, 0)
        counts += np.bincount(indices, minlength=4)
    expected = np.sqrt([1.0, 2.0, 3.0, 4.0]) / np.sqrt([1.0, 2.0, 3.0, 4.0]).sum()
    # 100k draws: the standard error is < 0.0016, and alpha=1 would be off by > 0.06.
    assert np.allclose(counts / counts.sum(), expected, atol=0.01)


def test_importance_weights_by_hand():
    sampler = prioritized([1.0, 3.0], alpha=1.0, beta=0.5)
    indices, weights = sampler.sample(2, 64, 0)
    probability = np.array([0.25, 0.75])[indices]
    by_hand = (2 * probability) ** -0.5 / (2 * 0.25) ** -0.5
    assert set(indices.tolist()) == {0, 1}  # both present: the max weight is item 0's
    assert np.allclose(weights, by_hand)
    assert weights.max() == 1.0
    assert np.isclose(weights[indices == 1][0], (1.5 / 0.5) ** -0.5)


def test_beta_schedule_follows_step():
    sampler = prioritized([1.0, 3.0], alpha=1.0, beta=Linear(0.0, 1.0, 10))
    _, weights = sampler.sample(2, 32, step=0)
    assert np.all(weights == 1.0)  # beta = 0
    indices, weights = sampler.sample(2, 32, step=10)
    assert np.allclose(weights[indices == 1], 1 / 3)  # beta = 1: (0.75 / 0.25)^-1


def test_stratified_sampling_takes_one_item_per_segment():
    sampler = prioritized([1.0, 1.0, 1.0, 1.0], alpha=1.0, beta=1.0)
    for _ in range(20):
        assert sampler.sample(4, 4, 0)[0].tolist() == [0, 1, 2, 3]


def test_new_items_get_the_max_priority_seen():
    sampler = prioritized([1.0, 5.0], alpha=1.0, beta=1.0)
    sampler.update_priorities(np.array([1]), np.array([0.5]))
    sampler.on_add(np.array([2, 70]))  # the tree grows to fit slot 70
    assert sampler.priorities(np.array([0, 1, 2, 70])).tolist() == [1.0, 0.5, 5.0, 5.0]


def test_eps_and_alpha_applied_to_priorities():
    sampler = PrioritizedSampler(alpha=0.5, eps=0.25, seed=0)
    sampler.on_add(np.arange(2))
    sampler.update_priorities(np.arange(2), np.array([0.0, 3.75]))
    assert sampler.priorities(np.arange(2)).tolist() == [0.5, 2.0]


def test_bad_priorities_and_arguments_raise_naming_them():
    sampler = prioritized([1.0, 1.0], alpha=1.0, beta=1.0)
    for bad in ([-1.0, 1.0], [np.nan, 1.0], [np.inf, 1.0]):
        with pytest.raises(ValueError, match="priorities"):
            sampler.update_priorities(np.arange(2), np.array(bad))
    with pytest.raises(ValueError, match="indices"):
        sampler.update_priorities(np.array([5]), np.array([1.0]))
    with pytest.raises(ValueError, match="alpha"):
        PrioritizedSampler(alpha=-1.0)
    with pytest.raises(ValueError, match="eps"):
        PrioritizedSampler(eps=-1.0)
    with pytest.raises(TypeError, match="beta"):
        PrioritizedSampler(beta="high")
    with pytest.raises(ValueError, match="beta"):
        prioritized([1.0], alpha=1.0, beta=-0.5).sample(1, 2, 0)
    with pytest.raises(TypeError, match="seed"):
        UniformSampler(seed="x")


@pytest.mark.parametrize(
    "make", [lambda: UniformSampler(3), lambda: prioritized([1, 2, 3], 0.6, 0.4, 3)]
)
def test_state_dict_round_trip_draws_the_same(make):
    sampler = make()
    sampler.on_add(np.arange(3))
    sampler.sample(3, 8, 0)
    state = sampler.state_dict()
    expected = sampler.sample(3, 8, 5)
    restored = make()
    restored.load_state_dict(state)
    got = restored.sample(3, 8, 5)
    assert np.array_equal(got[0], expected[0]) and np.array_equal(got[1], expected[1])


def test_prioritized_update_checks_and_sample_with_all_zero_priorities():
    sampler = prioritized([1.0, 2.0, 3.0], alpha=0.0, beta=1.0)  # alpha 0: every p^alpha is 1
    for bad in ([np.inf, 1.0, 1.0], [1.0, -0.5, 1.0]):
        with pytest.raises(ValueError, match="priorities"):
            sampler.update_priorities(np.arange(3), np.array(bad))
    with pytest.raises(ValueError, match="indices"):
        sampler.update_priorities(np.array([-1]), np.array([1.0]))
    sampler.update_priorities(np.array([[0, 2]]), np.array([[5.0, 7.0]]))  # any shape
    assert sampler.priorities(np.arange(3)).tolist() == [1.0, 1.0, 1.0]
    zero = prioritized([0.0, 0.0], alpha=1.0, beta=1.0)
    with pytest.raises(ValueError, match="priority"):
        zero.sample(2, 4, 0)


def test_prioritized_weights_are_computed_in_float64():
    sampler = prioritized([1e-50, 2e-50], alpha=1.0, beta=1.0)  # zero as float32
    indices, weights = sampler.sample(2, 64, 0)
    assert set(indices.tolist()) == {0, 1} and weights.dtype == np.float32
    assert weights[indices == 0].tolist() == [1.0] * int((indices == 0).sum())
    assert weights[indices == 1].tolist() == [0.5] * int((indices == 1).sum())
