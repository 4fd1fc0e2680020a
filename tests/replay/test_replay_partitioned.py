"""Partitioned memory: exact shares, routing by predicate and key, shortfall, wrap, state."""

import weakref

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dqnlib.replay.partitioned as partitioned_module
from dqnlib.replay import (
    FrameStorage,
    NStepInlet,
    Partition,
    PartitionedReplay,
    PartitionRouter,
    PrioritizedSampler,
    ReplayBuffer,
    UniformSampler,
    route_terminated,
)

INLETS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Each memory's `NStepInlet`, with the n-step settings it was made with."""


def make(partitions, n_step=1, num_envs=1, main_capacity=50, **kwargs):
    main = ReplayBuffer(main_capacity, (1,), np.float32, seed=0, **kwargs)
    buf = PartitionedReplay(main, partitions, seed=0)
    INLETS[buf] = NStepInlet(buf, num_envs=num_envs, n_step=n_step, gamma=0.5)
    return buf


def add(buf, values, term=None, key=None, num_envs=1):
    for v in values:
        obs = np.full((num_envs, 1), v, np.float32)
        terminated = np.full(num_envs, bool(term and term(v)))
        INLETS[buf].add(
            obs,
            np.zeros(num_envs, int),
            np.ones(num_envs),
            obs + 0.5,
            terminated,
            np.zeros(num_envs, bool),
            key=key,
        )


def parts_of(buf, indices):
    return np.searchsorted(buf._ends, indices, side="right")


def test_exact_counts_per_partition_in_every_batch():
    big = Partition("big", 10, 3, route=lambda t: t["obs"][:, 0] >= 100)
    odd = Partition("odd", 10, 0.25, route=lambda t: t["obs"][:, 0] % 2 == 1)
    buf = make([big, odd])
    add(buf, range(20))
    add(buf, range(100, 105))
    assert buf.fill_levels() == {"main": 10, "big": 5, "odd": 10}
    for _ in range(20):
        batch = buf.sample(16)
        part = parts_of(buf, batch.indices)
        assert np.bincount(part, minlength=3).tolist() == [9, 3, 4]
        obs = batch.obs[:, 0]
        assert np.all(obs[part == 1] >= 100)
        assert np.all(obs[part == 2] % 2 == 1) and np.all(obs[part == 2] < 100)
        assert np.all(obs[part == 0] % 2 == 0) and np.all(obs[part == 0] < 100)
        assert np.array_equal(batch.next_obs, batch.obs + 0.5)


def test_counts_and_bounds_follow_fill_levels_while_sampling_between_adds():
    rare = Partition("rare", 10, 4, route=lambda t: t["obs"][:, 0] >= 100)
    buf = make([rare], main_capacity=8)
    add(buf, range(3))
    for step in range(12):  # the partition fills one transition at a time, then wraps
        add(buf, [100 + step])
        for batch_size in (6, 16):
            batch = buf.sample(batch_size)
            part = parts_of(buf, batch.indices)
            held = min(step + 1, 10)
            assert int((part == 1).sum()) == min(4, held)
            local = batch.indices[part == 1] - buf._offsets[1]
            assert np.all(local < held)  # never a slot not yet written
            assert set(batch.obs[part == 0, 0].tolist()) <= {0.0, 1.0, 2.0}
    add(buf, range(3, 20))  # main grows past its old size and wraps: bounds follow it
    seen = {v for _ in range(30) for v in buf.sample(16).obs[:, 0].tolist() if v < 100}
    assert seen == set(range(12, 20))


def test_plain_uniform_partition_samplers_share_one_draw():
    def build(sampler):
        parts = [Partition(f"p{k}", 10, 0.25, key=f"p{k}", sampler=sampler(k)) for k in (1, 2, 3)]
        buf = make(parts)
        for k, key in enumerate(["main", "p1", "p2", "p3"]):
            add(buf, range(10 * k, 10 * k + 10), key=np.array([key]))
        return buf

    given_samplers, defaults = build(lambda k: UniformSampler(seed=k)), build(lambda k: None)
    for _ in range(5):
        a, b = given_samplers.sample(16), defaults.sample(16)
        assert np.array_equal(a.indices, b.indices)  # one draw from the memory's generator
        assert np.bincount(parts_of(given_samplers, a.indices), minlength=4).tolist() == [
            4,
            4,
            4,
            4,
        ]
        assert np.all(a.weights == 1.0)


def test_route_terminated_gets_n_step_transitions_accumulated_once():
    buf = make([Partition("fail", 10, 2, route=route_terminated)], n_step=3)
    add(buf, range(6), term=lambda v: v == 5)  # one episode of 6 steps, terminal at the end
    assert buf.fill_levels() == {"main": 3, "fail": 3}
    batch = buf.sample(40)
    fail = parts_of(buf, batch.indices) == 1
    assert fail.sum() == 2
    assert np.all(batch.discount[fail] == 0.0)
    assert set(batch.obs[fail, 0].tolist()) <= {3.0, 4.0, 5.0}
    assert set(batch.reward[~fail].tolist()) == {1.75}  # 1 + 0.5 + 0.25, three steps summed
    assert set(batch.obs[~fail, 0].tolist()) == {0.0, 1.0, 2.0}


def test_routing_by_key_first_match_wins_and_unknown_key_raises():
    first = Partition("first", 5, 1, route=lambda t: t["obs"][:, 0] == 0)
    keyed = Partition("keyed", 5, 1, key="success")
    buf = make([first, keyed], num_envs=2)
    add(buf, [0, 1, 2], key=np.array(["main", "success"]), num_envs=2)
    assert buf.fill_levels() == {"main": 2, "first": 2, "keyed": 2}
    with pytest.raises(ValueError, match="key"):
        add(buf, [3], key=np.array(["main", "sucess"]), num_envs=2)


def test_fractional_share_rounds_down():
    part = Partition("x", 5, 0.3, route=route_terminated)
    assert [part.count(b) for b in (1, 3, 9, 10, 64)] == [0, 0, 2, 3, 19]


def test_shortfall_comes_from_main():
    buf = make([Partition("rare", 5, 4, route=lambda t: t["obs"][:, 0] == 7)])
    add(buf, range(10))
    batch = buf.sample(8)
    part = parts_of(buf, batch.indices)
    assert len(batch.indices) == 8 and part.sum() == 1
    assert batch.obs[part == 1, 0].tolist() == [7.0]


def test_partition_capacity_wraps_around():
    buf = make([Partition("small", 3, 2, route=lambda t: t["obs"][:, 0] >= 10)])
    add(buf, [1, 10, 11, 12, 13, 14])
    assert buf.fill_levels() == {"main": 1, "small": 3}
    seen = set()
    for _ in range(30):
        batch = buf.sample(4)
        seen |= set(batch.obs[parts_of(buf, batch.indices) == 1, 0].tolist())
    assert seen == {12.0, 13.0, 14.0}


def test_update_priorities_reach_the_right_part():
    per = PrioritizedSampler(alpha=1.0, beta=1.0, eps=0.0, seed=0)
    buf = make([Partition("p", 4, 2, route=lambda t: t["obs"][:, 0] >= 10, sampler=per)])
    add(buf, [0, 1, 10, 11])
    offset = buf._offsets[1]
    buf.update_priorities(np.array([0, offset, offset + 1]), np.array([5.0, 0.0, -2.0]))
    assert per.priorities(np.arange(2)).tolist() == [0.0, 2.0]
    batch = buf.sample(6)
    assert np.all(batch.obs[parts_of(buf, batch.indices) == 1, 0] == 11.0)
    with pytest.raises(ValueError, match="indices"):
        buf.update_priorities(np.array([10_000]), np.array([1.0]))


def test_prioritized_main_with_uniform_partition():
    buf = make(
        [Partition("p", 4, 1, route=lambda t: t["obs"][:, 0] >= 10)],
        sampler=PrioritizedSampler(alpha=1.0, beta=1.0, eps=0.0, seed=0),
    )
    add(buf, [0, 1, 10])
    buf.update_priorities(np.array([0, 1]), np.array([0.0, 1.0]))
    batch = buf.sample(10)
    part = parts_of(buf, batch.indices)
    assert batch.obs[part == 0, 0].tolist() == [1.0] * 9 and part.sum() == 1


def test_bad_configuration_raises_naming_the_parameter():
    route = route_terminated
    with pytest.raises(ValueError, match="share"):
        make([Partition("a", 5, 0.6, route=route), Partition("b", 5, 0.5, route=route)])
    buf = make([Partition("a", 5, 6, route=route)])
    add(buf, [1])
    with pytest.raises(ValueError, match="share"):
        buf.sample(4)
    with pytest.raises(ValueError, match="share"):
        Partition("a", 5, 1.5, route=route)
    with pytest.raises(ValueError, match="route"):
        Partition("a", 5, 1)
    with pytest.raises(ValueError, match="name"):
        Partition("main", 5, 1, route=route)
    with pytest.raises(ValueError, match="names"):
        make([Partition("a", 5, 1, route=route), Partition("a", 5, 1, route=route)])
    with pytest.raises(ValueError, match="empty"):
        make([Partition("a", 5, 1, route=route)]).sample(2)


def test_state_dict_round_trip_samples_the_same_batch():
    def build():
        per = PrioritizedSampler(seed=2)
        return make(
            [
                Partition("fail", 5, 2, route=route_terminated, sampler=per),
                Partition("high", 5, 0.25, route=lambda t: t["obs"][:, 0] > 8),
            ],
            n_step=2,
        )

    buf = build()
    add(buf, range(12), term=lambda v: v % 4 == 3)
    buf.update_priorities(buf._offsets[1] + np.arange(3), np.array([1.0, 2.0, 3.0]))
    restored = build()
    restored.load_state_dict(buf.state_dict())
    assert restored.fill_levels() == buf.fill_levels()
    a, b = buf.sample(8, step=4), restored.sample(8, step=4)
    for field in ("obs", "action", "reward", "discount", "next_obs", "weights", "indices"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


@settings(max_examples=40, deadline=None)
@given(
    capacities=st.lists(st.integers(1, 6), min_size=1, max_size=3),
    shares=st.lists(st.one_of(st.integers(0, 5), st.floats(0.0, 0.5)), min_size=3, max_size=3),
    steps=st.integers(1, 30),
    batch_size=st.integers(1, 12),
    seed=st.integers(0, 1000),
)
def test_counts_are_honoured_for_random_configurations(capacities, shares, steps, batch_size, seed):
    k = len(capacities)
    partitions = [
        Partition(f"p{i}", c, s, route=lambda t, i=i: t["obs"][:, 0] % (k + 1) == i + 1)
        for i, (c, s) in enumerate(zip(capacities, shares, strict=False))
    ]
    if sum(p.share for p in partitions if isinstance(p.share, float)) > 1:
        return
    buf = make(partitions, main_capacity=7)
    values = np.random.default_rng(seed).integers(0, 10, steps)
    add(buf, values)
    levels = list(buf.fill_levels().values())
    assert levels == [
        min(c, int(np.sum(values % (k + 1) == g))) for g, c in enumerate([7, *capacities])
    ]
    wanted = [p.count(batch_size) for p in partitions]
    counts = [min(w, n) for w, n in zip(wanted, levels[1:], strict=True)]
    if levels[0] == 0:  # main's items split over the partitions by fill level
        counts = list(np.add(counts, largest_remainders(batch_size - sum(counts), levels[1:])))
    try:
        batch = buf.sample(batch_size)
    except ValueError as error:
        assert sum(wanted) > batch_size, error
        return
    part = np.bincount(parts_of(buf, batch.indices), minlength=k + 1)
    assert part[1:].tolist() == counts and part.sum() == batch_size
    assert np.all(batch.obs[:, 0] % (k + 1) == parts_of(buf, batch.indices))


def largest_remainders(count, sizes):
    """`count` split by `sizes`: floors, then +1 for the largest remainders (earlier first)."""
    sizes = np.asarray(sizes)
    exact = count * sizes
    shares = exact // sizes.sum()
    order = np.argsort(-(exact % sizes.sum()), kind="stable")
    shares[order[: count - shares.sum()]] += 1
    return shares


def test_empty_main_is_covered_by_the_partitions_holding_data():
    low = Partition("low", 10, 2, route=lambda t: t["obs"][:, 0] < 10)
    high = Partition("high", 10, 0.25, route=lambda t: t["obs"][:, 0] >= 100)
    buf = make([low, high])
    add(buf, [1, 2, 3, 100])
    assert buf.fill_levels() == {"main": 0, "low": 3, "high": 1}
    # Shares: low 2, high 2 of 8 -> low 2, high 1 (all it has); main's 5 split 3:1 by fill
    # level = 3.75 : 1.25 -> floors 3 and 1, the larger remainder (0.75) gets the last one.
    for _ in range(5):
        part = parts_of(buf, buf.sample(8).indices)
        assert np.bincount(part, minlength=3).tolist() == [0, 6, 2]
    add(buf, [101])  # high holds 2: main's 4 split 3:2 = 2.4 : 1.6 -> 2 and 1, then high +1
    part = parts_of(buf, buf.sample(8).indices)
    assert np.bincount(part, minlength=3).tolist() == [0, 4, 4]
    add(buf, [50])  # main holds data now: it takes its own items again
    batch = buf.sample(8)
    part = parts_of(buf, batch.indices)
    assert np.bincount(part, minlength=3).tolist() == [4, 2, 2]
    assert set(batch.obs[part == 0, 0].tolist()) == {50.0}


def test_empty_main_with_one_partition_and_a_prioritized_one():
    everything = Partition("all", 5, 1, route=lambda t: np.ones(len(t["obs"]), bool))
    buf = make([everything])
    add(buf, [1])
    batch = buf.sample(3)
    assert parts_of(buf, batch.indices).tolist() == [1, 1, 1]
    assert batch.obs[:, 0].tolist() == [1.0, 1.0, 1.0]
    per = PrioritizedSampler(alpha=1.0, beta=1.0, eps=0.0, seed=0)
    fail = Partition("fail", 5, 1, route=route_terminated, sampler=per)
    other = Partition("other", 5, 0, route=lambda t: t["obs"][:, 0] > 5)
    buf = make([fail, other])
    add(buf, [1, 2], term=lambda v: True)  # fail holds 2
    add(buf, [7])  # other holds 1 (share 0)
    # fail 1 + main's 5 split 2:1 -> 3.33 : 1.67 -> floors 3, 1; the last to other (0.67).
    part = parts_of(buf, buf.sample(6).indices)
    assert np.bincount(part, minlength=3).tolist() == [0, 4, 2]


def test_uses_priorities_is_true_when_any_part_is_prioritized():
    uniform = make([Partition("p", 5, 2, route=route_terminated)])
    assert uniform.uses_priorities is False
    in_partition = make(
        [Partition("p", 5, 2, route=route_terminated, sampler=PrioritizedSampler(seed=1))]
    )
    assert in_partition.uses_priorities is True
    in_main = make([Partition("p", 5, 2, route=route_terminated)], sampler=PrioritizedSampler())
    assert in_main.uses_priorities is True


def test_a_uniform_sampler_subclass_in_main_keeps_its_own_draw():
    class Counting(UniformSampler):
        # A sampler that draws its own way declares so: `uniform` (inherited True) lets the
        # partitioned memory draw its part in the shared vectorised draw instead of calling it.
        uniform = False
        calls = 0

        def sample(self, size, batch_size, step=0):
            Counting.calls += 1
            return super().sample(size, batch_size, step)

    buf = make([Partition("p", 5, 2, route=route_terminated)], sampler=Counting(0))
    add(buf, range(10))
    buf.sample(4)
    assert Counting.calls == 1


def composed(main):
    """`main` split by terminal and by obs >= 100; adds 0..9, 10 (terminal), 100, 101."""
    big = lambda t: t["obs"].reshape(len(t["obs"]), -1)[:, 0] >= 100  # noqa: E731
    frames = isinstance(main.storage, FrameStorage)
    parts = [
        Partition(name, 6, share, route=route,
                  storage=FrameStorage(6, main.observation_shape) if frames else None)
        for name, share, route in [("fail", 2, route_terminated), ("big", 0.25, big)]
    ]  # fmt: skip
    buf = PartitionedReplay(main, parts, seed=0)
    inlet = INLETS[buf] = NStepInlet(buf, n_step=2, gamma=0.5)
    for v in [*range(10), 10, 100, 101]:
        obs = np.full((1, *main.observation_shape), v, main.observation_dtype)
        inlet.add(obs, np.zeros(1, int), np.ones(1), obs, np.array([v == 10]), np.zeros(1, bool))
    return buf


@pytest.mark.parametrize("frames", [False, True])
def test_main_is_read_never_changed(frames):
    shape = (2, 2, 3) if frames else (1,)
    storage = FrameStorage(20, shape) if frames else None
    main = ReplayBuffer(20, shape, np.uint8, seed=0, storage=storage)
    storage, sampler = main.storage, main.sampler
    buf = composed(main)
    assert main.storage is storage and main.sampler is sampler
    assert buf.fill_levels() == {"main": 9, "fail": 2, "big": 1}
    assert len(main) == (9 if frames else 0)  # own storages use main's; the block does not
    batch = buf.sample(8)
    assert np.bincount(batch.partition, minlength=3).tolist() == [5, 2, 1]
    assert np.array_equal(batch.partition, parts_of(buf, batch.indices))
    assert np.all(batch.obs.reshape(8, -1).max(1)[batch.partition == 2] == 100)
    assert np.all(batch.discount[batch.partition == 1] == 0.0)
    batch.partition[:] = 7  # a batch's arrays are its own
    assert np.array_equal(buf.sample(8).partition, parts_of(buf, batch.indices))


def test_the_block_serves_a_batch_with_one_gather_and_no_part_reads(monkeypatch):
    buf = composed(ReplayBuffer(20, (1,), np.float32, seed=0))
    assert all(np.shares_memory(s._arrays["obs"], buf._block["obs"]) for s in buf._storages)
    assert not np.shares_memory(buf.main.storage._arrays["obs"], buf._block["obs"])
    calls, take = [], partitioned_module.gather
    monkeypatch.setattr(partitioned_module, "gather", lambda b, i: calls.append(i) or take(b, i))
    for s in buf._storages:
        monkeypatch.setattr(s, "get", lambda i: pytest.fail("a part read on its own"))
    batch = buf.sample(8)
    assert len(calls) == 1 and calls[0] is batch.indices
    assert batch.obs[batch.partition == 2, 0].tolist() == [100.0]


def test_state_keeps_the_buffer_layout_and_the_inlet_its_pending_windows():
    build = lambda: ReplayBuffer(20, (1,), np.float32, seed=0)  # noqa: E731
    buf, restored = composed(build()), composed(build())
    state = buf.state_dict()
    assert set(state["main"]) == set(build().state_dict())  # the layout written before loads
    restored.load_state_dict(state)
    INLETS[restored].load_state_dict(INLETS[buf].state_dict())
    for b in (buf, restored):  # the pending window (value 101) completes identically
        add(b, [5.0])
    assert restored.fill_levels() == buf.fill_levels() == {"main": 9, "fail": 2, "big": 2}
    a, b = buf.sample(8), restored.sample(8)
    assert np.array_equal(a.indices, b.indices) and np.array_equal(a.obs, b.obs)


def test_a_router_routes_where_transitions_are_made_and_the_memory_stores_as_routed():
    fail = Partition("fail", 5, 1, route=route_terminated)
    keyed = Partition("far", 5, 1, key="far")
    router = PartitionRouter([fail, keyed])
    transitions = {
        "obs": np.arange(4.0).reshape(4, 1),
        "action": np.zeros(4, int),
        "reward": np.ones(4),
        "discount": np.ones(4),
        "next_obs": np.zeros((4, 1)),
        "terminated": np.array([False, True, True, False]),
        "key": np.array(["main", "far", "main", "far"]),
    }
    parts = router.route(transitions)
    assert parts.tolist() == [0, 1, 1, 2]  # the first partition that takes it wins
    buf = make([fail, keyed])
    rows = buf.extend(transitions, parts)
    assert np.array_equal(parts_of(buf, rows), parts)
    assert buf.fill_levels() == {"main": 1, "fail": 2, "far": 1}
    with pytest.raises(ValueError, match="parts must be in"):
        buf.extend(transitions, np.array([0, 1, 2, 3]))
    with pytest.raises(ValueError, match="unknown partition keys"):
        router.route(transitions | {"key": np.array(["main", "near", "main", "far"])})


def test_the_0_2_add_still_works_with_a_deprecation_warning():
    main = ReplayBuffer(10, (1,), np.float32, n_step=2, gamma=0.5, seed=0)
    buf = PartitionedReplay(main, [Partition("fail", 5, 1, route=route_terminated)], seed=0)
    obs, no = np.zeros((1, 1), np.float32), np.array([False])
    with pytest.warns(DeprecationWarning, match="NStepInlet"):
        buf.add(obs, np.zeros(1, int), np.ones(1), obs, no, no)
    buf.add(obs, np.zeros(1, int), np.ones(1), obs, np.array([True]), no)
    assert buf.fill_levels() == {"main": 0, "fail": 2}
    assert set(buf.state_dict()["main"]) == {"storage", "sampler", "accumulator"}
