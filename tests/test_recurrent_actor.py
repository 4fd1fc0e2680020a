"""The actor's recurrent state: carried per env, reset where episodes end (terminated or
truncated) and envs reset, stored with each transition; predict's own state."""

import gymnasium as gym
import numpy as np
import torch

from dqnlib.agents import QActor
from dqnlib.collector import Collector
from dqnlib.envs.make import make_vec_env
from dqnlib.evaluation import evaluate
from dqnlib.networks import build_q_network


class Recorder:
    def __init__(self):
        self.rows = []

    def extend(self, transitions, parts=None):
        self.rows.append({k: np.array(v) for k, v in transitions.items()})


def recurrent_actor(space, kind="lstm"):
    torch.manual_seed(0)
    net = build_q_network(space, 2, hidden_sizes=(8,), recurrent=kind, recurrent_size=4)
    return QActor(net, 2)


def collect(env_id, steps, num_envs=2, **kwargs):
    env = make_vec_env(env_id, num_envs, **kwargs)
    actor = recurrent_actor(env.single_observation_space)
    sink = Recorder()
    collector = Collector(env, actor, sink, seed=3)
    collector.start()
    for _ in range(steps):
        collector.step()
        if collector.pending_reset.any():
            collector.reset_finished()
    rows = {k: np.concatenate([r[k] for r in sink.rows]) for k in sink.rows[0]}
    return rows, actor


def test_states_restart_at_zero_where_episodes_terminate():
    rows, _ = collect("dqnlib/RecallDelay-v0", 120)  # random delays: envs end at other steps
    starts, state = rows["episode_start"], rows["state"]
    assert starts.sum() >= 6 and (~starts).sum() > 0
    assert np.all(state[starts] == 0)  # the first step of each episode acts from zero
    assert np.all(np.abs(state[~starts]).sum(axis=1) > 0)  # later steps carry a state
    ends = np.flatnonzero(rows["terminated"])
    assert len(set(rows["env_id"][ends[:6]])) == 2


def test_states_restart_at_zero_after_a_truncation():
    rows, _ = collect("CartPole-v1", 40, max_episode_steps=6)
    starts = rows["episode_start"]
    assert starts.sum() >= 2 * 6  # truncated every 6 steps in each env
    assert np.all(rows["state"][starts] == 0)
    assert np.all(np.abs(rows["state"][~starts]).sum(axis=1) > 0)


def test_each_transition_carries_the_state_it_acted_from():
    rows, actor = collect("dqnlib/Recall-v0", 3, num_envs=1)
    net = actor.q_network
    with torch.no_grad():
        _, after_first = net.step(torch.as_tensor(rows["obs"][:1]), net.initial_state(1))
    torch.testing.assert_close(torch.as_tensor(rows["state"][1:2]), after_first)


def test_reset_state_zeroes_only_the_masked_envs():
    actor = recurrent_actor(gym.spaces.Box(-1, 1, (2,), np.float32))
    obs = np.ones((3, 2), dtype=np.float32)
    actor.act(obs, 0)
    before = actor.recurrent_state(3)
    actor.reset_state(np.array([False, True, False]))
    after = actor.recurrent_state(3)
    assert np.all(after[1] == 0) and np.array_equal(after[[0, 2]], before[[0, 2]])


def test_predict_carries_its_own_state_apart_from_acting():
    actor = recurrent_actor(gym.spaces.Box(-1, 1, (2,), np.float32), "gru")
    obs = np.ones((1, 2), dtype=np.float32)
    actor.act(obs, 0)
    acting = actor.recurrent_state(1)
    for _ in range(3):
        actor.predict(obs)
    assert np.array_equal(actor.recurrent_state(1), acting)  # evaluation leaves acting alone
    carried = actor._predict_hidden.numpy(1)
    assert np.abs(carried).sum() > 0
    actor.predict(obs, episode_start=np.array([True]))  # reset first, then one step
    with torch.no_grad():
        _, one = actor.q_network.step(torch.as_tensor(obs), actor.q_network.initial_state(1))
    torch.testing.assert_close(actor._predict_hidden.state, one)


def test_evaluation_resets_the_state_before_each_episode():
    env = gym.make("dqnlib/Recall-v0")
    actor = recurrent_actor(env.observation_space)
    resets = []
    evaluate(actor.predict, env, 4, seed=0, reset=lambda: resets.append(1))
    assert len(resets) == 4


def test_acting_takes_the_numpy_path_unless_told_not_to():
    space = gym.spaces.Box(-1, 1, (2,), np.float32)
    obs = np.ones((2, 2), dtype=np.float32)
    fast, slow = recurrent_actor(space), recurrent_actor(space)
    slow.numpy_acting = False
    for actor in (fast, slow):
        for _ in range(3):
            actor.act(obs, 0)
    assert fast._hidden._fast is not None and slow._hidden._fast is None
    np.testing.assert_allclose(fast.recurrent_state(2), slow.recurrent_state(2), atol=1e-5)
