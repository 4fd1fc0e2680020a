"""n-step accumulator: hand-computed windows (n=3, 2 envs) and a naive per-env reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.replay import NStepAccumulator

F, T = False, True


def step(acc, obs, reward, next_obs, term=(F, F), trunc=(F, F), **kwargs):
    obs = np.array(obs, dtype=np.float32)[:, None]
    next_obs = np.array(next_obs, dtype=np.float32)[:, None]
    action = np.arange(len(obs)) + 10 * obs[:, 0].astype(np.int64)
    return acc.add(
        obs, action, np.array(reward, float), next_obs, np.array(term), np.array(trunc), **kwargs
    )


def test_three_step_two_envs_terminated_and_truncated_by_hand():
    acc = NStepAccumulator(num_envs=2, n_step=3, gamma=0.5)
    assert step(acc, [0, 10], [1, 1], [1, 11]) is None
    out = step(acc, [1, 11], [2, 2], [2, 99], term=(F, T))  # env 1 terminates
    assert out["env_id"].tolist() == [1, 1]
    assert out["obs"][:, 0].tolist() == [10, 11]
    assert out["reward"].tolist() == [1 + 0.5 * 2, 2]
    assert out["discount"].tolist() == [0.0, 0.0]
    assert out["next_obs"][:, 0].tolist() == [99, 99]
    assert out["terminated"].tolist() == [T, T]
    assert out["episode_start"].tolist() == [T, F]
    out = step(acc, [2, 20], [3, 5], [3, 21])  # env 0 window full; env 1 new episode
    assert out["env_id"].tolist() == [0]
    assert out["obs"][:, 0].tolist() == [0]
    assert out["reward"].tolist() == [1 + 0.5 * 2 + 0.25 * 3]
    assert out["discount"].tolist() == [0.125]
    assert out["next_obs"][:, 0].tolist() == [3]
    assert out["action"].tolist() == [0]
    out = step(acc, [3, 21], [4, 6], [4, 77], trunc=(F, T))  # env 1 truncated: bootstraps
    assert out["env_id"].tolist() == [0, 1, 1]
    assert out["obs"][:, 0].tolist() == [1, 20, 21]
    assert out["reward"].tolist() == [2 + 0.5 * 3 + 0.25 * 4, 5 + 0.5 * 6, 6]
    assert out["discount"].tolist() == [0.125, 0.25, 0.5]
    assert out["next_obs"][:, 0].tolist() == [4, 77, 77]
    assert out["terminated"].tolist() == [F, F, F]
    assert out["episode_start"].tolist() == [F, T, F]
    assert out["action"].tolist() == [10, 201, 211]


def test_key_from_first_step_and_flags_ored_over_window():
    acc = NStepAccumulator(num_envs=1, n_step=2, gamma=1.0)
    assert step1(acc, 0, 1.0, key=np.array(["a"]), flags={"life": np.array([F])}) is None
    out = step1(acc, 1, 1.0, key=np.array(["bb"]), flags={"life": np.array([T])})
    assert out["key"].tolist() == ["a"] and out["life"].tolist() == [T]
    out = step1(acc, 2, 1.0, key=np.array(["ccc"]), flags={"life": np.array([F])}, term=True)
    assert out["key"].tolist() == ["bb", "ccc"]  # wider strings are kept whole
    assert out["life"].tolist() == [T, F]
    assert out["reward"].tolist() == [2.0, 1.0]
    with pytest.raises(ValueError, match="key"):
        step1(acc, 3, 1.0, flags={"life": np.array([F])})
    with pytest.raises(ValueError, match="flags"):
        step1(acc, 3, 1.0, key=np.array(["a"]))


def step1(acc, t, reward, term=False, **kwargs):
    return step(acc, [t], [reward], [t + 1], (term,), (F,), **kwargs)


def test_one_step_fast_path():
    acc = NStepAccumulator(num_envs=2, n_step=1, gamma=0.9)
    out = step(acc, [0, 10], [1, 2], [1, 11], term=(T, F))
    assert out["reward"].tolist() == [1, 2]
    assert np.allclose(out["discount"], [0.0, 0.9])
    assert out["episode_start"].tolist() == [T, T]
    out = step(acc, [5, 11], [1, 2], [6, 12])
    assert out["episode_start"].tolist() == [T, F]


def test_bad_arguments_name_the_parameter():
    with pytest.raises(ValueError, match="num_envs"):
        NStepAccumulator(0, 1, 0.9)
    with pytest.raises(ValueError, match="n_step"):
        NStepAccumulator(1, 0, 0.9)
    with pytest.raises(ValueError, match="gamma"):
        NStepAccumulator(1, 1, 1.1)
    with pytest.raises(ValueError, match="flags"):
        step(NStepAccumulator(2, 1, 0.9), [0, 0], [0, 0], [0, 0], flags={"reward": np.zeros(2)})


def naive(episodes_steps, n, gamma):
    """Reference: per env, a list of (t, r, next, term, trunc); returns emitted tuples."""
    out, window = [], []
    for t, r, nxt, term, trunc in episodes_steps:
        window.append((t, r))
        if term or trunc:
            for j in range(len(window)):
                rs = [w[1] for w in window[j:]]
                ret = sum(gamma**k * x for k, x in enumerate(rs))
                out.append((window[j][0], ret, gamma ** len(rs) * (not term), nxt))
            window = []
        elif len(window) == n:
            ret = sum(gamma**k * x for k, (_, x) in enumerate(window))
            out.append((window[0][0], ret, gamma**n, nxt))
            window.pop(0)
    return out


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 4),
    envs=st.integers(1, 3),
    steps=st.integers(1, 25),
    seed=st.integers(0, 2**16),
)
def test_matches_naive_reference(n, envs, steps, seed):
    rng = np.random.default_rng(seed)
    gamma = 0.9
    acc = NStepAccumulator(envs, n, gamma)
    got = {e: [] for e in range(envs)}
    history = {e: [] for e in range(envs)}
    for t in range(steps):
        obs = np.full(envs, t, np.float32) + 100 * np.arange(envs)
        reward = rng.integers(-3, 4, envs).astype(float)
        term, trunc = rng.random(envs) < 0.2, rng.random(envs) < 0.1
        nxt = obs + 0.5
        out = acc.add(obs[:, None], np.zeros(envs, np.int64), reward, nxt[:, None], term, trunc)
        for e in range(envs):
            history[e].append((obs[e], reward[e], nxt[e], term[e], trunc[e]))
        if out is not None:
            for o, r, d, x, e in zip(
                out["obs"][:, 0],
                out["reward"],
                out["discount"],
                out["next_obs"][:, 0],
                out["env_id"],
                strict=True,
            ):
                got[e].append((o, r, d, x))
    for e in range(envs):
        expected = naive(history[e], n, gamma)
        assert len(got[e]) == len(expected)
        for g, x in zip(got[e], expected, strict=True):
            assert g[0] == x[0] and g[3] == x[3]
            assert np.isclose(g[1], x[1]) and np.isclose(g[2], x[2])


def test_state_dict_round_trip_keeps_pending_windows():
    acc = NStepAccumulator(num_envs=2, n_step=3, gamma=0.5)
    step(acc, [0, 10], [1, 1], [1, 11], key=np.array([1, 2]))
    restored = NStepAccumulator(num_envs=2, n_step=3, gamma=0.5)
    restored.load_state_dict(acc.state_dict())
    a = step(acc, [1, 11], [2, 2], [2, 12], term=(T, T), key=np.array([1, 2]))
    b = step(restored, [1, 11], [2, 2], [2, 12], term=(T, T), key=np.array([1, 2]))
    assert a.keys() == b.keys()
    for name in a:
        assert np.array_equal(a[name], b[name])
    assert a["reward"].tolist() == [2.0, 2.0, 2.0, 2.0]
