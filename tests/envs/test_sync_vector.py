"""DirectSyncVectorEnv gives what gymnasium's SyncVectorEnv gives, step for step and reset for
reset, and its cheaper action check answers as gymnasium's does."""

import gymnasium as gym
import numpy as np
import pytest

from dqnlib.envs.sync_vector import DirectSyncVectorEnv, _Int64Discrete


def test_the_int64_action_check_answers_as_gymnasiums_for_every_kind_of_value():
    values = [np.int64(-2), np.int64(-1), np.int64(1), np.int64(2), np.int64(9)]
    values += [np.int32(1), np.uint8(1), 1, -1, 5, True, 1.0, np.array(1), np.array([1]), "1"]
    for space in (gym.spaces.Discrete(3, start=-1), gym.spaces.Discrete(3, dtype=np.int32)):
        quick = gym.spaces.Discrete(int(space.n), start=int(space.start), dtype=space.dtype)
        quick.__class__ = _Int64Discrete
        for value in values:
            assert quick.contains(value) is space.contains(value), (space, value)


@pytest.mark.parametrize("copy", [True, False])
def test_steps_and_masked_resets_match_gymnasiums_sync_vector_env(copy):
    make = [lambda: gym.make("CartPole-v1")] * 3
    ours = DirectSyncVectorEnv(make, copy=copy)
    theirs = gym.vector.SyncVectorEnv(
        make, copy=copy, autoreset_mode=gym.vector.AutoresetMode.DISABLED
    )
    assert type(ours.envs[0].unwrapped.action_space) is _Int64Discrete
    assert ours.single_action_space == theirs.single_action_space
    assert np.array_equal(ours.reset(seed=5)[0], theirs.reset(seed=5)[0])
    rng, resets = np.random.default_rng(0), 0
    for _ in range(300):
        actions = rng.integers(0, 2, 3)
        got, want = ours.step(actions), theirs.step(actions)
        for mine, gym_s in zip(got[:4], want[:4], strict=True):
            assert np.array_equal(mine, gym_s)
        done = got[2] | got[3]
        if done.any():
            resets += 1
            obs, info = ours.reset(options={"reset_mask": done.copy()})
            gym_obs, gym_info = theirs.reset(options={"reset_mask": done.copy()})
            assert np.array_equal(obs, gym_obs) and info.keys() == gym_info.keys()
            assert np.array_equal(ours._autoreset_envs, theirs._autoreset_envs)
    assert resets > 5
    with pytest.raises(ValueError, match="at least one True"):  # gymnasium's own checks
        ours.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
