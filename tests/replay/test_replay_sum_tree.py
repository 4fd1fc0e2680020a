"""Sum tree: a hand-drawn tree, a naive numpy reference, duplicates, state round trip."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.replay import SumTree


def test_hand_drawn_four_leaf_tree():
    tree = SumTree(4)
    tree.update(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    #        10
    #     3      7
    #   1   2  3   4
    assert tree.total == 10.0
    assert tree._nodes[1:4].tolist() == [10.0, 3.0, 7.0]
    queries = np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99, 10.0, 12.0, -1.0])
    assert tree.find_prefix_sum(queries).tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 3, 3, 0]


def test_zero_leaves_are_never_found():
    tree = SumTree(4)
    tree.update(np.arange(4), np.array([1.0, 0.0, 0.0, 4.0]))
    assert tree.find_prefix_sum(np.array([0.5, 1.0, 1.5, 4.99, 5.0])).tolist() == [0, 3, 3, 3, 3]
    tree.update(np.arange(4), np.array([1.0, 4.0, 0.0, 0.0]))  # empty right half
    assert tree.find_prefix_sum(np.array([4.999, 5.0, 6.0])).tolist() == [1, 1, 1]


def test_duplicate_indices_last_write_wins_and_max_tracks():
    tree = SumTree(3)  # padded to 4 leaves
    tree.update(np.array([0, 1, 2]), np.array([1.0, 2.0, 4.0]))
    tree.update(np.array([2, 0, 2]), np.array([5.0, 0.5, 7.0]))
    assert tree.get(np.arange(3)).tolist() == [0.5, 2.0, 7.0]
    assert tree.total == 9.5
    assert tree.max_value == 7.0
    tree.update(np.array([2]), np.array([1.0]))
    assert tree.max_value == 7.0  # never decreases


def test_bad_inputs_name_the_parameter():
    with pytest.raises(ValueError, match="capacity"):
        SumTree(0)
    tree = SumTree(4)
    with pytest.raises(ValueError, match="values"):
        tree.update(np.array([0]), np.array([-1.0]))
    with pytest.raises(ValueError, match="values"):
        tree.update(np.array([0]), np.array([np.nan]))
    with pytest.raises(ValueError, match="indices"):
        tree.update(np.array([4]), np.array([1.0]))
    with pytest.raises(ValueError, match="total"):
        tree.find_prefix_sum(np.array([0.0]))


@settings(max_examples=60, deadline=None)
@given(
    capacity=st.integers(1, 40),
    updates=st.lists(
        st.lists(st.tuples(st.integers(0, 1000), st.integers(0, 9)), min_size=1, max_size=20),
        min_size=1,
        max_size=6,
    ),
    seed=st.integers(0, 2**16),
)
def test_matches_naive_reference(capacity, updates, seed):
    tree, reference = SumTree(capacity), np.zeros(capacity)
    for batch in updates:
        indices = np.array([i % capacity for i, _ in batch])
        values = np.array([float(v) for _, v in batch])  # integers: sums are exact
        tree.update(indices, values)
        for i, v in zip(indices, values, strict=True):
            reference[i] = v
        assert tree.total == reference.sum()
        assert np.array_equal(tree.get(np.arange(capacity)), reference)
    if reference.sum() > 0:
        cumsum = np.cumsum(reference)
        queries = np.concatenate(
            [np.random.default_rng(seed).random(50) * cumsum[-1], cumsum[cumsum < cumsum[-1]]]
        )
        expected = np.searchsorted(cumsum, queries, side="right")
        assert np.array_equal(tree.find_prefix_sum(queries), expected)
        assert np.all(reference[tree.find_prefix_sum(queries)] > 0)


def test_state_dict_round_trip_rebuilds_internal_nodes():
    tree = SumTree(5)
    tree.update(np.arange(5), np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    restored = SumTree(5)
    restored.load_state_dict(tree.state_dict())
    assert restored.total == 15.0
    assert restored.max_value == 5.0
    queries = np.linspace(0, 14.9, 30)
    assert np.array_equal(restored.find_prefix_sum(queries), tree.find_prefix_sum(queries))
