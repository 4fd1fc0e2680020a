"""Property tests over the replay API: random shapes, capacities, n-steps and priorities."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.replay import (
    NStepInlet,
    Partition,
    PartitionedReplay,
    PrioritizedSampler,
    ReplayBuffer,
)

shapes = st.lists(st.integers(1, 4), min_size=1, max_size=3).map(tuple)
priority = st.one_of(
    st.floats(0.0, 1e3),
    st.sampled_from([float("nan"), float("inf"), -1.0]),
)


@settings(max_examples=60, deadline=None)
@given(
    shape=shapes,
    capacity=st.integers(1, 20),
    num_envs=st.integers(1, 3),
    n_step=st.integers(1, 4),
    steps=st.integers(1, 25),
    batch_size=st.integers(1, 16),
    alpha=st.floats(0.0, 1.0),
    new_priorities=st.lists(priority, min_size=1, max_size=16),
    seed=st.integers(0, 2**16),
)
def test_prioritized_buffer_invariants(
    shape, capacity, num_envs, n_step, steps, batch_size, alpha, new_priorities, seed
):
    rng = np.random.default_rng(seed)
    sampler = PrioritizedSampler(alpha=alpha, beta=0.5, eps=1e-3, seed=seed)
    buffer = ReplayBuffer(capacity, shape, np.float32, sampler=sampler)
    inlet = NStepInlet(buffer, num_envs=num_envs, n_step=n_step, gamma=0.9)
    for _ in range(steps):
        obs = rng.normal(size=(num_envs, *shape)).astype(np.float32)
        inlet.add(obs, rng.integers(0, 3, num_envs), rng.normal(size=num_envs), obs,
                   rng.random(num_envs) < 0.2, rng.random(num_envs) < 0.1)  # fmt: skip
    assert 0 <= len(buffer) <= capacity
    if len(buffer) == 0:
        with pytest.raises(ValueError, match="empty"):
            buffer.sample(batch_size)
        return
    batch = buffer.sample(batch_size)
    assert batch.obs.shape == (batch_size, *shape) and batch.obs.dtype == np.float32
    assert np.all((batch.indices >= 0) & (batch.indices < len(buffer)))
    assert np.all((batch.weights > 0) & (batch.weights <= 1.0 + 1e-6))
    assert np.all((batch.discount >= 0) & (batch.discount <= 0.9 + 1e-6))
    td = np.array((new_priorities * batch_size)[:batch_size])
    if np.all(np.isfinite(td)):  # TD errors may be negative: the priority is |td| + eps
        buffer.update_priorities(batch.indices, td)
    else:
        with pytest.raises(ValueError, match="priorities"):
            buffer.update_priorities(batch.indices, td)
    stored = sampler.priorities(np.arange(len(buffer)))
    assert sampler._tree.total == pytest.approx(stored.sum(), rel=1e-9, abs=1e-12)
    assert np.all(stored >= 0)


@settings(max_examples=40, deadline=None)
@given(
    main_capacity=st.integers(1, 10),
    capacity=st.integers(1, 5),
    share=st.integers(0, 6),
    batch_size=st.integers(1, 10),
    steps=st.integers(1, 30),
    seed=st.integers(0, 2**16),
)
def test_partitioned_prioritized_counts_and_errors(
    main_capacity, capacity, share, batch_size, steps, seed
):
    rng = np.random.default_rng(seed)
    main = ReplayBuffer(main_capacity, (2,), np.float32, sampler=PrioritizedSampler(seed=seed))
    failure = Partition("failure", capacity, share, route=lambda t: t["terminated"],
                        sampler=PrioritizedSampler(seed=seed + 1))  # fmt: skip
    replay = PartitionedReplay(main, [failure])
    inlet = NStepInlet(replay)
    for _ in range(steps):
        obs = rng.normal(size=(1, 2)).astype(np.float32)
        inlet.add(obs, np.array([0]), np.array([1.0]), obs, rng.random(1) < 0.3, np.array([False]))
    levels = replay.fill_levels()
    assert levels["main"] <= main_capacity and levels["failure"] <= capacity
    from_failure = min(share, levels["failure"])
    if levels["main"] == 0:  # the failure memory covers main's share while main is empty
        from_failure = batch_size
    if share > batch_size:
        with pytest.raises(ValueError):
            replay.sample(batch_size)
        return
    batch = replay.sample(batch_size)
    in_failure = batch.discount == 0.0
    assert int(in_failure.sum()) == from_failure
    replay.update_priorities(batch.indices, np.abs(rng.normal(size=batch_size)))
