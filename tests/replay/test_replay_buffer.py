"""ReplayBuffer and ArrayStorage: dtypes, wrap-around, validation, priorities, state."""

import numpy as np
import pytest

from dqnlib.replay import ArrayStorage, Batch, PrioritizedSampler, ReplayBuffer, Storage

F, T = False, True


def add(buf, t, reward=1.0, term=False, trunc=False):
    e = buf.num_envs
    obs = np.full((e, *buf.observation_shape), t, dtype=buf.observation_dtype)
    buf.add(
        obs, np.full(e, t % 3), np.full(e, reward), obs + 1, np.full(e, term), np.full(e, trunc)
    )


def test_uint8_observations_stay_uint8_and_batch_dtypes():
    buf = ReplayBuffer(10, (2, 3), np.uint8, seed=0)
    for t in range(4):
        add(buf, t)
    batch = buf.sample(5)
    assert isinstance(batch, Batch)
    assert batch.obs.dtype == np.uint8 and batch.next_obs.dtype == np.uint8
    assert batch.obs.shape == (5, 2, 3)
    assert batch.reward.dtype == np.float32 and batch.discount.dtype == np.float32
    assert batch.weights.dtype == np.float32 and batch.indices.dtype == np.int64
    assert batch.action.dtype == np.int64
    assert np.array_equal(batch.next_obs, batch.obs + 1)
    assert np.allclose(batch.discount, 0.99)


def test_capacity_wrap_around_keeps_the_newest():
    buf = ReplayBuffer(5, (1,), np.float32, seed=0)
    for t in range(7):
        add(buf, t)
    assert len(buf) == 5
    stored = buf.storage.get(np.arange(5))["obs"][:, 0]
    assert stored.tolist() == [5, 6, 2, 3, 4]
    assert set(buf.sample(200).obs[:, 0].tolist()) == {2, 3, 4, 5, 6}


def test_storage_batch_larger_than_capacity_and_protocol():
    storage = ArrayStorage(3, (1,), np.float32)
    assert isinstance(storage, Storage)
    data = {
        "obs": np.arange(5, dtype=np.float32)[:, None],
        "action": np.arange(5),
        "reward": np.ones(5),
        "discount": np.ones(5),
        "next_obs": np.arange(5, dtype=np.float32)[:, None],
    }
    slots = storage.add(data)
    assert slots.tolist() == [0, 1, 2]
    assert storage.get(np.arange(3))["obs"][:, 0].tolist() == [2, 3, 4]
    assert storage.add({k: v[:2] for k, v in data.items()}).tolist() == [0, 1]


def test_split_storages_are_views_of_one_block():
    block, (a, b) = ArrayStorage.split([2, 3], (1,), np.uint8)
    data = {k: np.full((1, 1) if k.endswith("obs") else 1, 7) for k in ("obs", "next_obs")}
    data |= {"action": np.array([1]), "reward": np.array([2.0]), "discount": np.array([0.5])}
    assert b.add(data).tolist() == [0]
    assert block["obs"][2, 0] == 7 and block["reward"][2] == 2.0 and len(a) == 0


def test_n_step_through_buffer_with_two_envs():
    buf = ReplayBuffer(10, (1,), np.float32, num_envs=2, n_step=2, gamma=0.5, seed=0)
    obs = np.array([[0.0], [10.0]], np.float32)
    buf.add(
        obs, np.zeros(2, int), np.array([1.0, 2.0]), obs + 1, np.array([F, T]), np.array([F, F])
    )
    buf.add(
        obs + 1, np.zeros(2, int), np.array([3.0, 4.0]), obs + 2, np.array([F, F]), np.array([F, F])
    )
    data = buf.storage.get(np.arange(len(buf)))
    assert data["obs"][:, 0].tolist() == [10.0, 0.0]
    assert data["reward"].tolist() == [2.0, 2.5]
    assert data["discount"].tolist() == [0.0, 0.25]
    assert data["next_obs"][:, 0].tolist() == [11.0, 2.0]


def test_construction_validation_names_the_parameter():
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(0, (1,), np.float32)
    with pytest.raises(ValueError, match="gamma"):
        ReplayBuffer(5, (1,), np.float32, gamma=1.5)
    with pytest.raises(ValueError, match="n_step"):
        ReplayBuffer(5, (1,), np.float32, n_step=0)
    with pytest.raises(ValueError, match="num_envs"):
        ReplayBuffer(5, (1,), np.float32, num_envs=0)
    with pytest.raises(ValueError, match="storage"):
        ReplayBuffer(5, (1,), np.float32, storage=ArrayStorage(4, (1,), np.float32))


def test_add_and_sample_validation_names_the_field():
    buf = ReplayBuffer(5, (2,), np.uint8, num_envs=2)
    good = dict(
        obs=np.zeros((2, 2), np.uint8),
        action=np.zeros(2, np.int64),
        reward=np.zeros(2),
        next_obs=np.zeros((2, 2), np.uint8),
        terminated=np.zeros(2, bool),
        truncated=np.zeros(2, bool),
    )
    bad_cases = {
        "obs": np.zeros((2, 3), np.uint8),
        "next_obs": np.zeros((2, 2), np.float32),  # float into a uint8 buffer
        "action": np.zeros(3, np.int64),
        "reward": np.array([0.0, np.nan]),
        "terminated": np.zeros(1, bool),
    }
    with pytest.raises(ValueError, match="empty"):
        buf.sample(2)
    for field, value in bad_cases.items():
        with pytest.raises(ValueError, match=field):
            buf.add(**(good | {field: value}))
    buf.add(**good)
    with pytest.raises(ValueError, match="batch_size"):
        buf.sample(0)
    with pytest.raises(TypeError, match="batch_size"):
        buf.sample(2.0)


def test_prioritized_buffer_updates_from_absolute_td_errors():
    buf = ReplayBuffer(4, (1,), np.float32, sampler=PrioritizedSampler(1.0, 1.0, 0.0, seed=0))
    for t in range(4):
        add(buf, t)
    buf.update_priorities(np.arange(4), np.array([-1.0, 0.0, 0.0, 3.0]))
    batch = buf.sample(1000)
    assert set(batch.indices.tolist()) == {0, 3}
    assert np.isclose((batch.indices == 3).mean(), 0.75, atol=0.01)
    with pytest.raises(ValueError, match="priorities"):
        buf.update_priorities(np.arange(2), np.array([np.nan, 1.0]))
    with pytest.raises(ValueError, match="td_errors"):
        buf.update_priorities(np.arange(2), np.zeros(3))


@pytest.mark.parametrize("prioritized", [False, True])
def test_state_dict_round_trip_samples_the_same_batch(prioritized):
    def make():
        sampler = PrioritizedSampler(seed=1) if prioritized else None
        return ReplayBuffer(8, (1,), np.uint8, n_step=3, gamma=0.9, sampler=sampler, seed=1)

    buf = make()
    for t in range(11):
        add(buf, t, reward=t, term=t == 6)
    if prioritized:
        buf.update_priorities(np.arange(4), np.arange(4.0))
    restored = make()
    restored.load_state_dict(buf.state_dict())
    for b in (buf, restored):
        add(b, 11, term=True)  # pending windows were restored too
    a, b = buf.sample(16, step=3), restored.sample(16, step=3)
    for field in ("obs", "action", "reward", "discount", "next_obs", "weights", "indices"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


@pytest.mark.filterwarnings("ignore:overflow")
@pytest.mark.parametrize("num_envs", [1, 2])
def test_reward_check_catches_non_finite_but_not_a_sum_overflow(num_envs):
    buf = ReplayBuffer(5, (1,), np.float32, num_envs=num_envs)
    obs, no = np.zeros((num_envs, 1), np.float32), np.zeros(num_envs, bool)
    for bad in (np.nan, np.inf, -np.inf):
        reward = np.full(num_envs, bad)
        with pytest.raises(ValueError, match="reward"):
            buf.add(obs, np.zeros(num_envs, int), reward, obs, no, no)
    assert len(buf) == 0
    buf.add(obs, np.zeros(num_envs, int), np.full(num_envs, 1e308), obs, no, no)  # sum overflows
    assert len(buf) == num_envs
