"""Sum trees (numpy k-ary and numba binary): hand-drawn trees, a naive reference, duplicates,
state round trips between the two, and the backend choice."""

import importlib.util

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.replay import PrioritizedSampler, SumTree, sum_tree_backend

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="needs the fast extra (numba)")
if HAVE_NUMBA:
    from dqnlib.replay.compiled_sum_tree import CompiledSumTree


def numpy_tree(capacity, arity=32, top_size=4096):
    return SumTree(capacity, arity, top_size)


def compiled_tree(capacity, arity=None, top_size=None):  # one layout: arity and top ignored
    return CompiledSumTree(capacity)


BACKENDS = [
    pytest.param(numpy_tree, id="numpy"),
    pytest.param(compiled_tree, id="numba", marks=needs_numba),
]
TREES = pytest.mark.parametrize("make", BACKENDS)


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


@TREES
@pytest.mark.parametrize("top_size", [1, 4096])  # a descent through blocks, or the top alone
@pytest.mark.parametrize("arity", [2, 3, 32])
def test_zero_leaves_are_never_found(make, arity, top_size):
    tree = make(4, arity, top_size)
    tree.update(np.arange(4), np.array([1.0, 0.0, 0.0, 4.0]))
    assert tree.find_prefix_sum(np.array([0.5, 1.0, 1.5, 4.99, 5.0])).tolist() == [0, 3, 3, 3, 3]
    tree.update(np.arange(4), np.array([1.0, 4.0, 0.0, 0.0]))  # empty right half
    assert tree.find_prefix_sum(np.array([4.999, 5.0, 6.0])).tolist() == [1, 1, 1]


@TREES
def test_duplicate_indices_last_write_wins_and_max_tracks(make):
    tree = make(3)  # padded to a whole block, or to 4 binary leaves
    tree.update(np.array([0, 1, 2]), np.array([1.0, 2.0, 4.0]))
    tree.update(np.array([2, 0, 2]), np.array([5.0, 0.5, 7.0]))
    assert tree.get(np.arange(3)).tolist() == [0.5, 2.0, 7.0]
    assert tree.total == 9.5
    assert tree.max_value == 7.0
    tree.update(np.array([2]), np.array([1.0]))
    assert tree.max_value == 7.0  # never decreases


@TREES
def test_bad_inputs_name_the_parameter(make):
    with pytest.raises(ValueError, match="capacity"):
        make(0)
    with pytest.raises(TypeError, match="capacity"):
        make(4.0)
    with pytest.raises(ValueError, match="arity"):
        SumTree(4, arity=1)
    with pytest.raises(ValueError, match="top_size"):
        SumTree(4, top_size=0)
    tree = make(4)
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
@TREES
def test_matches_naive_reference(make, capacity, updates, seed, arity, top_size):
    tree, reference = make(capacity, arity, top_size), np.zeros(capacity)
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


@TREES
@pytest.mark.parametrize("top_size", [1, 4096])
def test_unsorted_repeats_and_queries_after_several_updates(make, top_size):
    tree = make(300, 4, top_size)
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


@needs_numba
def test_hand_drawn_binary_tree_of_the_compiled_backend():
    tree = CompiledSumTree(5)  # 8 leaves, the last 3 padding
    tree.update(np.arange(5), np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    #                 15
    #         10              5
    #     3       7       5       0
    #   1   2   3   4   5   0   0   0
    assert tree._nodes[1:8].tolist() == [15.0, 10.0, 5.0, 3.0, 7.0, 5.0, 0.0]
    queries = np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99, 10.0, 14.99, 15.0, 99.0, -1.0])
    assert tree.find_prefix_sum(queries).tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4, 4, 0]
    assert tree.find(np.array([9.5]))[1].tolist() == [4.0]  # the found leaf's value


@needs_numba
@pytest.mark.parametrize(
    ("source", "target"), [(numpy_tree, compiled_tree), (compiled_tree, numpy_tree)]
)
def test_state_loads_across_backends(source, target):
    tree = source(7)
    tree.update(np.arange(7), np.array([3.0, 0.0, 1.0, 4.0, 1.0, 5.0, 9.0]))
    restored = target(7)
    restored.load_state_dict(tree.state_dict())
    assert restored.total == 23.0
    assert restored.max_value == 9.0
    queries = np.arange(0.0, 23.0, 0.5)
    assert np.array_equal(restored.find_prefix_sum(queries), tree.find_prefix_sum(queries))
    with pytest.raises(ValueError, match="leaves"):
        target(8).load_state_dict(tree.state_dict())


@needs_numba
def test_samplers_on_both_backends_draw_the_same_slots():
    # Integer priorities with alpha 1 and eps 0: every sum is exact, so the same generator
    # state must pick the same slots and weights in both trees, before and after updates.
    samplers = [
        PrioritizedSampler(alpha=1.0, eps=0.0, seed=3, backend=b) for b in ("numpy", "numba")
    ]
    rng = np.random.default_rng(0)
    for sampler in samplers:
        sampler.on_add(np.arange(50))
    for step in range(20):
        draws = [s.sample(50, 16, step) for s in samplers]
        assert np.array_equal(draws[0][0], draws[1][0])
        assert np.array_equal(draws[0][1], draws[1][1])
        priorities = rng.integers(0, 6, 16).astype(float)
        for sampler in samplers:
            sampler.update_priorities(draws[0][0], priorities)
    assert np.array_equal(
        samplers[0].priorities(np.arange(50)), samplers[1].priorities(np.arange(50))
    )


@needs_numba
def test_backend_choice():
    assert sum_tree_backend("numpy") is SumTree
    assert sum_tree_backend("numba") is CompiledSumTree
    assert sum_tree_backend("auto") is CompiledSumTree  # numba is installed here
    with pytest.raises(ValueError, match="backend"):
        sum_tree_backend("cuda")


def test_auto_backend_without_numba_is_the_numpy_tree(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "numba" else real(n, *a)
    )
    assert sum_tree_backend("auto") is SumTree
    assert isinstance(PrioritizedSampler()._tree, SumTree)
    with pytest.raises(ImportError, match=r"dqnlib\[fast\]"):
        sum_tree_backend("numba")
    with pytest.raises(ImportError, match="fast"):
        PrioritizedSampler(backend="numba")
