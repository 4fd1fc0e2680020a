"""Peng's Q(lambda) returns and the RolloutBuffer PQN computes them from."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.math.returns import q_lambda_returns
from dqnlib.training.rollout import RolloutBuffer


def col(*values):
    """A [T, 1] tensor."""
    return torch.tensor(values)[:, None]


def test_lambda_zero_is_one_step():
    """lambda 0: G_t = r_t + d_t * v_t, whatever continues says."""
    r, d, v = col(1.0, 2.0, 3.0), col(0.9, 0.0, 0.5), col(10.0, 20.0, 30.0)
    got = q_lambda_returns(r, d, v, col(1.0, 1.0, 1.0), 0.0)
    torch.testing.assert_close(got, col(1.0 + 9.0, 2.0, 3.0 + 15.0))


def test_lambda_one_is_monte_carlo_with_truncation_and_termination():
    """gamma 0.9, r = 1..5, v = 10..50; truncation after t=1 (c 0, d 0.9), termination at t=3.

    G4 = 5 + 0.9*50 = 50 (last step bootstraps); G3 = 4 (d 0); G2 = 3 + 0.9*4 = 6.6;
    G1 = 2 + 0.9*20 = 20 (bootstrap at the cut); G0 = 1 + 0.9*2 + 0.81*20 = 19."""
    r = col(1.0, 2.0, 3.0, 4.0, 5.0)
    d = col(0.9, 0.9, 0.9, 0.0, 0.9)
    v = col(10.0, 20.0, 30.0, 40.0, 50.0)
    c = col(1.0, 0.0, 1.0, 0.0, 0.0)
    got = q_lambda_returns(r, d, v, c, 1.0)
    torch.testing.assert_close(got, col(19.0, 20.0, 6.6, 4.0, 50.0))


def test_intermediate_lambda_by_hand():
    """lambda 0.5, d 0.5, r [1, 2, 3], v [4, 6, 8], c [1, 1, 0]:
    G2 = 3 + 0.5*8 = 7; G1 = 2 + 0.5*(0.5*6 + 0.5*7) = 5.25;
    G0 = 1 + 0.5*(0.5*4 + 0.5*5.25) = 3.3125."""
    half = col(0.5, 0.5, 0.5)
    got = q_lambda_returns(col(1.0, 2.0, 3.0), half, col(4.0, 6.0, 8.0), col(1.0, 1.0, 0.0), 0.5)
    torch.testing.assert_close(got, col(3.3125, 5.25, 7.0))


def test_two_envs_are_independent():
    """Env 0 is the lambda-0.5 case above; env 1 terminates at t=0 and runs on."""
    r = torch.tensor([[1.0, 5.0], [2.0, 1.0], [3.0, 1.0]])
    d = torch.tensor([[0.5, 0.0], [0.5, 0.5], [0.5, 0.5]])
    v = torch.tensor([[4.0, 100.0], [6.0, 2.0], [8.0, 2.0]])
    c = torch.tensor([[1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    # env 1: G2 = 1 + 0.5*2 = 2; G1 = 1 + 0.5*(0.5*2 + 0.5*2) = 2; G0 = 5 (terminal).
    got = q_lambda_returns(r, d, v, c, 0.5)
    torch.testing.assert_close(got, torch.tensor([[3.3125, 5.0], [5.25, 2.0], [7.0, 2.0]]))


def test_rejects_bad_arguments():
    """lambda outside [0, 1] and mismatched shapes raise."""
    one = col(1.0)
    with pytest.raises(ValueError, match="lam"):
        q_lambda_returns(one, one, one, one, 1.5)
    with pytest.raises(ValueError, match="share"):
        q_lambda_returns(one, one, col(1.0, 2.0), one, 0.5)


columns = st.lists(st.tuples(st.floats(-5, 5), st.floats(0, 1), st.floats(-5, 5),
                             st.booleans()), min_size=1, max_size=6)  # fmt: skip


def unpack(rows):
    r, d, v, c = (torch.tensor(x, dtype=torch.float32)[:, None] for x in zip(*rows, strict=True))
    return r, d, v, c


@settings(max_examples=50, deadline=None)
@given(a=columns, b=columns, lam=st.floats(0, 1))
def test_property_envs_do_not_mix(a, b, lam):
    """Each column of a two-env rollout equals the return computed for that env alone."""
    t = min(len(a), len(b))
    ra, da, va, ca = unpack(a[:t])
    rb, db, vb, cb = unpack(b[:t])
    both = q_lambda_returns(*(torch.cat(p, 1) for p in ((ra, rb), (da, db), (va, vb), (ca, cb))),
                            lam)  # fmt: skip
    torch.testing.assert_close(both[:, :1], q_lambda_returns(ra, da, va, ca, lam))
    torch.testing.assert_close(both[:, 1:], q_lambda_returns(rb, db, vb, cb, lam))


@settings(max_examples=50, deadline=None)
@given(rows=columns)
def test_property_lambda_extremes(rows):
    """lam 0: r + d v. lam 1 without cuts: sum_k (prod d) r + (prod d) v_last."""
    r, d, v, c = unpack(rows)
    torch.testing.assert_close(q_lambda_returns(r, d, v, c, 0.0), r + d * v)
    t = len(r)
    cont = torch.ones(t, 1)
    cont[-1] = 0.0
    got = q_lambda_returns(r, d, v, cont, 1.0)
    for s in range(t):
        total, scale = 0.0, 1.0
        for k in range(s, t):
            total += scale * r[k, 0].item()
            scale *= d[k, 0].item()
        total += scale * v[-1, 0].item()
        assert got[s, 0].item() == pytest.approx(total, abs=1e-4)


# ------------------------------------------------------------------ buffer
def step(env_ids, obs, start, reward=1.0):
    """One collector step for ``env_ids``: obs value ``obs``, next_obs obs + 1."""
    n = len(env_ids)
    value = np.full((n, 1), obs, np.float32)
    return {
        "obs": value, "action": np.zeros(n, np.int64), "reward": np.full(n, reward, np.float32),
        "discount": np.full(n, 0.9, np.float32), "next_obs": value + 1,
        "episode_start": np.asarray(start, bool), "env_id": np.asarray(env_ids),
    }  # fmt: skip


def filled_buffer():
    """Env 1 starts a new episode at step 1; env 0 runs one step ahead (step 3)."""
    buf = RolloutBuffer(3, 2, (1,), np.float32)
    buf.extend(step([0, 1], 0.0, [True, True]))
    buf.extend(step([0, 1], 1.0, [False, True]))
    assert not buf.ready
    buf.extend(step([0, 1], 2.0, [False, False]))
    buf.extend(step([0], 3.0, [True], reward=7.0))
    return buf


def test_rollout_continues_and_ready():
    """continues[t, e] = 0 where step t+1 of env e starts an episode, and at the last step."""
    buf = filled_buffer()
    assert buf.ready and len(buf) == 6
    out = buf.rollout()
    np.testing.assert_array_equal(out["continues"], [[1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(out["obs"][:, :, 0], [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])
    assert out["reward"].shape == (3, 2)


def test_clear_moves_steps_run_ahead_to_the_front():
    """After clear(), env 0's fourth step is its first; env 1 is empty."""
    buf = filled_buffer()
    buf.clear()
    np.testing.assert_array_equal(buf.filled, [1, 0])
    assert not buf.ready and len(buf) == 1
    assert buf.arrays["obs"][0, 0, 0] == 3.0 and buf.arrays["reward"][0, 0] == 7.0
    assert buf.arrays["episode_start"][0, 0]
    buf.extend(step([1], 5.0, [True]))
    np.testing.assert_array_equal(buf.filled, [1, 1])
    assert buf.arrays["obs"][0, 1, 0] == 5.0


def test_extend_rejects_duplicates_and_drops_oldest_when_full():
    """One row per env per step. An env at 2 * length = 6 rows (nobody consumed) drops its
    oldest 3 steps before the 7th: env 0 then holds steps 3, 4, 5, 6; env 1 is untouched."""
    buf = RolloutBuffer(3, 2, (1,), np.float32)
    with pytest.raises(ValueError, match="one transition per env"):
        buf.extend(step([0, 0], 0.0, [True, False]))
    buf.extend(step([1], 9.0, [True]))
    for i in range(7):
        buf.extend(step([0], float(i), [i == 0]))
    np.testing.assert_array_equal(buf.filled, [4, 1])
    np.testing.assert_array_equal(buf.arrays["obs"][:4, 0, 0], [3.0, 4.0, 5.0, 6.0])
    assert buf.arrays["obs"][0, 1, 0] == 9.0
    np.testing.assert_array_equal(buf.rollout()["obs"][:, 0, 0], [3.0, 4.0, 5.0])


def test_state_dict_round_trip():
    """A loaded buffer holds the same arrays, fill levels and sampling state."""
    buf = filled_buffer()
    other = RolloutBuffer(3, 2, (1,), np.float32, seed=123)
    other.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(other.filled, buf.filled)
    for name, value in buf.arrays.items():
        np.testing.assert_array_equal(other.arrays[name], value)
    np.testing.assert_array_equal(other.rollout()["continues"], buf.rollout()["continues"])
    np.testing.assert_array_equal(other.sample(5).indices, buf.sample(5).indices)
    with pytest.raises(ValueError, match="shape"):
        RolloutBuffer(4, 2, (1,), np.float32).load_state_dict(buf.state_dict())
