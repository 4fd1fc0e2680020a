"""ReplayBuffer and ArrayStorage: dtypes, wrap-around, validation, priorities, state."""

import numpy as np
import pytest

from dqnlib.replay import (
    ArrayStorage,
    Batch,
    NStepInlet,
    PrioritizedSampler,
    ReplayBuffer,
    Storage,
)

F, T = False, True


def add(inlet, t, reward=1.0, term=False, trunc=False):
    e = inlet.num_envs
    obs = np.full((e, *inlet.observation_shape), t, dtype=inlet.observation_dtype)
    inlet.add(
        obs, np.full(e, t % 3), np.full(e, reward), obs + 1, np.full(e, term), np.full(e, trunc)
    )


def test_uint8_observations_stay_uint8_and_batch_dtypes():
    buf = ReplayBuffer(10, (2, 3), np.uint8, seed=0)
    inlet = NStepInlet(buf)
    for t in range(4):
        add(inlet, t)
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
    inlet = NStepInlet(buf)
    for t in range(7):
        add(inlet, t)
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
    buf = ReplayBuffer(10, (1,), np.float32, seed=0)
    inlet = NStepInlet(buf, num_envs=2, n_step=2, gamma=0.5)
    obs = np.array([[0.0], [10.0]], np.float32)
    inlet.add(
        obs, np.zeros(2, int), np.array([1.0, 2.0]), obs + 1, np.array([F, T]), np.array([F, F])
    )
    inlet.add(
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
    buf = ReplayBuffer(5, (1,), np.float32)
    with pytest.raises(ValueError, match="gamma"):
        NStepInlet(buf, gamma=1.5)
    with pytest.raises(ValueError, match="n_step"):
        NStepInlet(buf, n_step=0)
    with pytest.raises(ValueError, match="num_envs"):
        NStepInlet(buf, num_envs=0)
    with pytest.raises(ValueError, match="storage"):
        ReplayBuffer(5, (1,), np.float32, storage=ArrayStorage(4, (1,), np.float32))


def test_add_and_sample_validation_names_the_field():
    buf = ReplayBuffer(5, (2,), np.uint8)
    inlet = NStepInlet(buf, num_envs=2)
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
            inlet.add(**(good | {field: value}))
    inlet.add(**good)
    with pytest.raises(ValueError, match="batch_size"):
        buf.sample(0)
    with pytest.raises(TypeError, match="batch_size"):
        buf.sample(2.0)


def test_prioritized_buffer_updates_from_absolute_td_errors():
    buf = ReplayBuffer(4, (1,), np.float32, sampler=PrioritizedSampler(1.0, 1.0, 0.0, seed=0))
    inlet = NStepInlet(buf)
    for t in range(4):
        add(inlet, t)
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
        buf = ReplayBuffer(8, (1,), np.uint8, sampler=sampler, seed=1)
        return buf, NStepInlet(buf, n_step=3, gamma=0.9)

    buf, inlet = make()
    for t in range(11):
        add(inlet, t, reward=t, term=t == 6)
    if prioritized:
        buf.update_priorities(np.arange(4), np.arange(4.0))
    restored, restored_inlet = make()
    restored.load_state_dict(buf.state_dict())
    restored_inlet.load_state_dict(inlet.state_dict())
    assert set(buf.state_dict()) == {"storage", "sampler"}  # the windows are the inlet's
    for i in (inlet, restored_inlet):
        add(i, 11, term=True)  # pending windows were restored too
    a, b = buf.sample(16, step=3), restored.sample(16, step=3)
    for field in ("obs", "action", "reward", "discount", "next_obs", "weights", "indices"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


@pytest.mark.filterwarnings("ignore:overflow")
@pytest.mark.parametrize("num_envs", [1, 2])
def test_reward_check_catches_non_finite_but_not_a_sum_overflow(num_envs):
    buf = ReplayBuffer(5, (1,), np.float32)
    inlet = NStepInlet(buf, num_envs=num_envs)
    obs, no = np.zeros((num_envs, 1), np.float32), np.zeros(num_envs, bool)
    for bad in (np.nan, np.inf, -np.inf):
        reward = np.full(num_envs, bad)
        with pytest.raises(ValueError, match="reward"):
            inlet.add(obs, np.zeros(num_envs, int), reward, obs, no, no)
    assert len(buf) == 0
    inlet.add(obs, np.zeros(num_envs, int), np.full(num_envs, 1e308), obs, no, no)  # sum overflows
    assert len(buf) == num_envs


class DictOnlyStorage:
    """A custom `Storage` without `add_one`: the buffer must use its general `add`."""

    def __init__(self, capacity, shape):
        self.inner = ArrayStorage(capacity, shape, np.float32)
        self.capacity, self.added = capacity, []

    def __len__(self):
        return len(self.inner)

    def add(self, transitions):
        self.added.append(sorted(transitions))
        return self.inner.add(transitions)

    def get(self, indices):
        return self.inner.get(indices)

    def state_dict(self):
        return self.inner.state_dict()

    def load_state_dict(self, state):
        self.inner.load_state_dict(state)


def single_steps(count, seed=0):
    """Single-env steps with terminals and truncations (numpy inputs of the exact dtypes)."""
    rng = np.random.default_rng(seed)
    for t in range(count):
        obs = rng.normal(size=(1, 2)).astype(np.float32)
        yield (obs, np.array([t % 3]), rng.normal(size=1), obs + 1,
               np.array([t % 5 == 4]), np.array([t % 7 == 6]))  # fmt: skip


@pytest.mark.parametrize("n_step", [1, 3])
@pytest.mark.parametrize("prioritized", [False, True])
def test_single_add_fast_path_stores_what_the_general_path_stores(prioritized, n_step):
    def make(storage=None):
        sampler = PrioritizedSampler(seed=0) if prioritized else None
        buf = ReplayBuffer(6, (2,), np.float32, sampler=sampler, storage=storage)
        return buf, NStepInlet(buf, gamma=0.9, n_step=n_step)

    (fast, fast_in), (general, general_in) = make(), make(DictOnlyStorage(6, (2,)))
    for i, step in enumerate(single_steps(15)):  # wraps around the capacity twice
        obs, action, reward, next_obs, terminated, truncated = step
        # Every third add to `fast` takes the general path too (a list reward), mid-window.
        reward = reward.tolist() if i % 3 == 2 else reward
        fast_in.add(obs, action, reward, next_obs, terminated, truncated)
        general_in.add(*step)
    # Every add that completed transitions went through the dict path. With n_step=3 the
    # episodes 0-4, 5-6, 7-9, 10-13 and 14 complete some on 3 + 1 + 1 + 2 + 1 adds.
    assert len(general.storage.added) == (15 if n_step == 1 else 8)
    assert general.storage.added[0][:3] == ["action", "discount", "env_id"]
    a, b = fast.state_dict(), general.state_dict()
    a_in, b_in = fast_in.state_dict()["accumulator"], general_in.state_dict()["accumulator"]
    for name in ("cursor", "size", "obs", "action", "discount", "next_obs"):
        assert np.array_equal(a["storage"][name], b["storage"][name]), name
    # The n-step sums add in another order: equal to float32 rounding.
    np.testing.assert_allclose(a["storage"]["reward"], b["storage"]["reward"], rtol=1e-6)
    if n_step == 1:
        g = np.float32(0.9)  # slots 0..5 hold steps 12, 13, 14, 9, 10, 11; 9, 14 terminal
        assert a["storage"]["discount"].tolist() == [g, g, 0.0, 0.0, g, g]
    for name in ("episode_start", "head", "count"):
        assert np.array_equal(a_in[name], b_in[name]), name
    for name, pending in b_in["pending"].items():
        assert np.array_equal(a_in["pending"][name], pending), name
    if prioritized:
        assert a["sampler"]["seen"] == b["sampler"]["seen"] == 6
        assert np.array_equal(a["sampler"]["tree"]["leaves"], b["sampler"]["tree"]["leaves"])


def test_single_add_fast_path_n_step_returns_by_hand():
    buf = ReplayBuffer(10, (1,), np.float32)
    inlet = NStepInlet(buf, n_step=2, gamma=0.5)
    no, yes = np.array([False]), np.array([True])
    steps = [(1.0, no, no), (2.0, no, no), (4.0, no, no), (8.0, yes, no), (16.0, no, no),
             (32.0, no, yes)]  # fmt: skip
    for t, (reward, term, trunc) in enumerate(steps):
        obs = np.array([[float(t)]], np.float32)
        inlet.add(obs, np.array([t]), np.array([reward]), obs + 100, term, trunc)
    data = buf.storage.get(np.arange(len(buf)))
    # Windows of 2: (0,1) (1,2) (2,3 terminal) (3 terminal) | (4,5 truncated) (5 truncated).
    assert data["obs"][:, 0].tolist() == [0, 1, 2, 3, 4, 5]
    assert data["reward"].tolist() == [1 + 0.5 * 2, 2 + 0.5 * 4, 4 + 0.5 * 8, 8, 16 + 16, 32]
    assert data["discount"].tolist() == [0.25, 0.25, 0.0, 0.0, 0.25, 0.5]
    assert data["next_obs"][:, 0].tolist() == [101, 102, 103, 103, 105, 105]


def test_single_add_tracks_episode_starts_across_both_paths():
    buf = ReplayBuffer(10, (1,), np.float32)
    inlet = NStepInlet(buf)
    general_add, starts = buf.storage.add, []

    def spy(transitions):  # only the general path calls storage.add
        starts.append(bool(transitions["episode_start"][0]))
        return general_add(transitions)

    buf.storage.add = spy
    obs, no, yes = np.zeros((1, 1), np.float32), np.array([False]), np.array([True])
    for fast_done, general_reward in ((yes, [1.0]), (no, [1.0]), (no, [1]), (yes, [1])):
        inlet.add(obs, np.array([0]), np.array([1.0]), obs, no, fast_done)  # fast: no spy call
        inlet.add(obs, np.array([0]), general_reward, obs, no, no)  # a list: the general path
    # The first add fixes the spec (general path, first of its episode); 3 adds went fast.
    assert starts == [True, True, False, False, True]
    assert len(buf) == 8 and inlet.accumulator.state_dict()["episode_start"].tolist() == [False]


def test_single_add_converts_or_rejects_like_the_general_path():
    buf = ReplayBuffer(5, (2,), np.uint8)
    inlet = NStepInlet(buf)
    no = np.array([False])
    good = dict(obs=np.zeros((1, 2), np.uint8), action=np.array([1]), reward=np.array([0.5]),
                next_obs=np.ones((1, 2), np.uint8), terminated=no, truncated=no)  # fmt: skip
    bad_cases = {
        "obs": np.zeros((1, 3), np.uint8),
        "next_obs": np.zeros((1, 2), np.float32),
        "action": np.zeros((1, 1), np.int64),
        "reward": np.array([np.nan]),
        "terminated": np.zeros(2, bool),
        "truncated": np.zeros((1, 1), bool),
    }
    for field, value in bad_cases.items():
        with pytest.raises(ValueError, match=field):
            inlet.add(**(good | {field: value}))
    assert len(buf) == 0
    inlet.add(**good)  # the fast path
    converted = {"obs": np.array([[3, 4]], np.uint16), "action": np.array([2], np.int32),
                 "reward": [2], "terminated": np.array([1]), "truncated": [False]}  # fmt: skip
    inlet.add(**(good | converted))  # the general path converts
    data = buf.storage.get(np.arange(2))
    assert data["obs"].tolist() == [[0, 0], [3, 4]] and data["obs"].dtype == np.uint8
    assert data["action"].tolist() == [1, 2] and data["reward"].tolist() == [0.5, 2.0]
    assert data["discount"].tolist() == [np.float32(0.99), 0.0]


def test_single_add_follows_a_replaced_storage():
    buf = ReplayBuffer(4, (1,), np.float32)
    inlet = NStepInlet(buf)
    add(inlet, 1)
    buf.storage = ArrayStorage(4, (1,), np.float32)
    add(inlet, 2)
    add(inlet, 3)
    assert buf.storage.get(np.arange(2))["obs"][:, 0].tolist() == [2.0, 3.0]


def test_rows_read_as_the_accumulators_dict_and_a_buffer_writes_them_alike():
    """One door: the collector's single-env rows are a mapping any sink can read (the same
    columns and dtypes as the general path's dict); a buffer over a row-writing storage
    stores them as it stores that dict."""
    fast = ReplayBuffer(8, (2,), np.float32)
    fast_in = NStepInlet(fast, n_step=2)
    seen = []

    class Sink:
        observation_shape, observation_dtype = (2,), np.float32
        action_shape, action_dtype = (), np.int64

        def extend(self, transitions):
            seen.append({k: np.array(v) for k, v in transitions.items()})

    general_in = NStepInlet(Sink(), n_step=2)
    for step in single_steps(9):
        fast_in.add(*step)
        general_in.add(*step)
    assert len(fast) == sum(len(s["obs"]) for s in seen) > 0
    columns = {k: np.concatenate([s[k] for s in seen]) for k in seen[0]}
    assert sorted(columns) == sorted(
        ["obs", "action", "reward", "discount", "next_obs", "terminated", "env_id", "episode_start"]
    )
    assert columns["reward"].dtype == columns["discount"].dtype == np.float64
    assert columns["terminated"].dtype == columns["episode_start"].dtype == bool
    stored = fast.storage.get(np.arange(len(fast)))
    for name in ("obs", "action", "discount", "next_obs"):
        assert np.array_equal(stored[name], columns[name].astype(stored[name].dtype)), name
    assert columns["env_id"].tolist() == [0] * len(fast)
    assert columns["episode_start"][0] and columns["terminated"].any()


def test_extend_returns_slots_and_refuses_parts_of_a_partition():
    buf = ReplayBuffer(3, (1,), np.float32)
    data = {"obs": np.zeros((2, 1)), "action": np.zeros(2, int), "reward": np.ones(2),
            "discount": np.ones(2), "next_obs": np.zeros((2, 1))}  # fmt: skip
    assert buf.extend(data).tolist() == [0, 1]
    assert buf.extend(data, parts=np.zeros(2, int)).tolist() == [2, 0]
    with pytest.raises(ValueError, match="parts"):
        buf.extend(data, parts=np.ones(2, int))


def test_the_0_2_add_still_works_with_a_deprecation_warning():
    buf = ReplayBuffer(5, (1,), np.float32, n_step=2, gamma=0.5)
    obs, no = np.zeros((1, 1), np.float32), np.array([False])
    with pytest.warns(DeprecationWarning, match="NStepInlet"):
        buf.add(obs, np.array([0]), np.array([1.0]), obs, no, no)
    buf.add(obs, np.array([0]), np.array([2.0]), obs, no, np.array([True]))
    assert buf.storage.get(np.arange(len(buf)))["reward"].tolist() == [2.0, 2.0]
    restored = ReplayBuffer(5, (1,), np.float32, n_step=2, gamma=0.5)
    buf.add(obs, np.array([0]), np.array([4.0]), obs, no, no)  # one pending window
    with pytest.warns(DeprecationWarning):
        restored.load_state_dict(buf.state_dict())
    for b in (buf, restored):
        b.add(obs, np.array([0]), np.array([8.0]), obs, no, np.array([True]))
    assert restored.storage.get(np.arange(4))["reward"].tolist() == [2.0, 2.0, 8.0, 8.0]
