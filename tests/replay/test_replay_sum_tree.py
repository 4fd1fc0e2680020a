"""Sum tree: a hand-drawn tree, a naive numpy reference, duplicates, state round trip."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.replay import SumTree


def test_hand_drawn_binary_four_leaf_tree():
    tree = SumTree(4, arity=2, top_size=2)  # descend to the single top block
    tree.update(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    #        10
    #     3      7
    #   1   2  3   4
    assert tree.total == 10.0
    assert tree._values[1].ravel().tolist() == [3.0, 7.0]
    queries = np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99, 10.0, 12.0, -1.0])
    assert tree.find_prefix_sum(queries).tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 3, 3, 0]


def test_hand_drawn_four_ary_tree_with_padding():
    tree = SumTree(10, arity=4, top_size=4)  # leaves padded to 12 (3 blocks), 3 parents to 4
    tree.update(np.arange(10), np.arange(1.0, 11.0))
    #                       55
    #      10          26           19          0
    #   1 2 3 4     5 6 7 8     9 10 0 0
    assert tree._values[1].ravel().tolist() == [10.0, 26.0, 19.0, 0.0]
    assert tree.total == 55.0
    queries = np.array([0.0, 9.99, 10.0, 14.99, 15.0, 35.99, 36.0, 44.99, 45.0, 54.99, 55.0, 99.0])
    assert tree.find_prefix_sum(queries).tolist() == [0, 3, 4, 4, 5, 7, 8, 8, 9, 9, 9, 9]
    tree.update(np.array([9, 5]), np.array([0.0, 0.5]))  # parents are recomputed
    assert tree._values[1].ravel().tolist() == [10.0, 20.5, 9.0, 0.0]
    assert tree.total == 39.5
    assert tree.find_prefix_sum(np.array([15.0, 15.49, 15.5, 39.5])).tolist() == [5, 5, 6, 8]


@pytest.mark.parametrize("top_size", [1, 4096])  # a descent through blocks, or the top alone
@pytest.mark.parametrize("arity", [2, 3, 32])
def test_zero_leaves_are_never_found(arity, top_size):
    tree = SumTree(4, arity=arity, top_size=top_size)
    tree.update(np.arange(4), np.array([1.0, 0.0, 0.0, 4.0]))
    assert tree.find_prefix_sum(np.array([0.5, 1.0, 1.5, 4.99, 5.0])).tolist() == [0, 3, 3, 3, 3]
    tree.update(np.arange(4), np.array([1.0, 4.0, 0.0, 0.0]))  # empty right half
    assert tree.find_prefix_sum(np.array([4.999, 5.0, 6.0])).tolist() == [1, 1, 1]


def test_duplicate_indices_last_write_wins_and_max_tracks():
    tree = SumTree(3)  # padded to one block of `arity` leaves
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
    with pytest.raises(ValueError, match="arity"):
        SumTree(4, arity=1)
    with pytest.raises(ValueError, match="top_size"):
        SumTree(4, top_size=0)
    with pytest.raises(TypeError, match="capacity"):
        SumTree(4.0)
    tree = SumTree(4)
    with pytest.raises(ValueError, match="values"):
        tree.update(np.array([0]), np.array([-1.0]))
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="values"):
            tree.update(np.array([0, 1]), np.array([1.0, bad]))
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
    arity=st.sampled_from([2, 3, 4, 32]),
    top_size=st.sampled_from([1, 5, 4096]),
)
def test_matches_naive_reference(capacity, updates, seed, arity, top_size):
    tree, reference = SumTree(capacity, arity, top_size), np.zeros(capacity)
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


def test_levels_stop_at_the_first_small_enough_level():
    sizes = [[v.size for v in SumTree(c, 4, top)._values] for c, top in ((3, 1), (40, 16), (40, 1))]
    assert sizes == [[4], [40, 12], [40, 12, 4]]


@pytest.mark.parametrize("top_size", [1, 4096])
def test_unsorted_repeats_and_queries_after_several_updates(top_size):
    tree = SumTree(300, arity=4, top_size=top_size)
    reference = np.zeros(300)
    rng = np.random.default_rng(0)
    for _ in range(20):  # sorted, sorted with repeats, unsorted with repeats
        indices = rng.integers(0, 300, 16)
        for order in (np.sort(indices), indices):
            values = rng.integers(0, 5, 16).astype(float)
            tree.update(order, values)
            for i, v in zip(order, values, strict=True):
                reference[i] = v
    assert np.array_equal(tree.get(np.arange(300)), reference)
    assert tree.total == reference.sum()
    cumsum = np.cumsum(reference)
    queries = np.concatenate([cumsum[cumsum < cumsum[-1]], rng.random(100) * cumsum[-1]])
    assert np.array_equal(tree.find_prefix_sum(queries), np.searchsorted(cumsum, queries, "right"))


def test_state_dict_round_trip_rebuilds_internal_nodes():
    tree = SumTree(5, arity=2, top_size=1)
    tree.update(np.arange(5), np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    assert tree.state_dict()["leaves"].tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    restored = SumTree(5, arity=3)  # the state is the leaves: any layout restores it
    restored.load_state_dict(tree.state_dict())
    assert restored.total == 15.0
    assert restored.max_value == 5.0
    queries = np.linspace(0, 14.9, 30)
    assert np.array_equal(restored.find_prefix_sum(queries), tree.find_prefix_sum(queries))
