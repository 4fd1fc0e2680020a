"""The open seams: update rules, learn(batch), actors, collectors, injection, registry, record."""

import multiprocessing as mp
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

import dqnlib
from dqnlib import build_trainer
from dqnlib.agents import DQNAgent, QActor
from dqnlib.builders import build_actor, build_agent, make_vec_env
from dqnlib.collector import Collector
from dqnlib.config import ConfigError
from dqnlib.math import taken
from dqnlib.replay import (
    Batch,
    NStepInlet,
    Partition,
    PartitionedReplay,
    ReplayBuffer,
    route_terminated,
)
from dqnlib.rules import TDRule
from dqnlib.target_update import HardUpdate, hard_update
from dqnlib.update_rule import RuleOutput, TensorBatch

OBS = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
ACTIONS = gym.spaces.Discrete(2)


def quick_config(*overrides, steps=600):
    return dqnlib.resolve_config(
        "CartPole-v1", "ddqn", seed=0, steps=steps,
        overrides=["eval.every_steps=0", "early_stop.threshold=null", "train.learning_starts=200",
                   "network.hidden_sizes=[16]", *overrides],
    )  # fmt: skip


def batch_of(n=8, seed=0):
    rng = np.random.default_rng(seed)
    return Batch(
        obs=rng.normal(size=(n, 4)).astype(np.float32),
        action=rng.integers(0, 2, n),
        reward=rng.normal(size=n).astype(np.float32),
        discount=np.full(n, 0.9, np.float32),
        next_obs=rng.normal(size=(n, 4)).astype(np.float32),
        weights=np.ones(n, np.float32),
        indices=np.arange(n),
    )


def test_injected_network_is_the_one_that_trains_and_is_recorded():
    net = nn.Sequential(nn.Linear(4, 8), nn.ReLU(), nn.Linear(8, 2))
    before = [p.detach().clone() for p in net.parameters()]
    trainer = build_trainer(quick_config(), network=net, progress=False)
    assert trainer.agent.q_network is net
    trainer.run()
    assert all(not torch.equal(a, b) for a, b in zip(before, net.parameters(), strict=True))
    record = trainer.config.to_dict()
    assert record["network"]["name"] == "object:torch.nn.modules.container.Sequential"
    assert record["objects"] == {"network": "torch.nn.modules.container.Sequential"}


def test_a_config_naming_an_object_cannot_be_rebuilt():
    trainer = build_trainer(quick_config(), network=nn.Linear(4, 2), progress=False)
    with pytest.raises(ConfigError, match=r"Python object .* cannot rebuild it"):
        build_trainer(trainer.config, progress=False)


def test_an_optimizer_of_another_network_is_refused():
    old, new = nn.Linear(4, 2), nn.Linear(4, 2)
    with pytest.raises(ValueError, match="does not hold any parameter of q_network"):
        DQNAgent(new, 2, optimizer=torch.optim.Adam(old.parameters()))


def test_swapped_target_update_arguments_are_refused():
    online = nn.Linear(4, 2)
    target = nn.Linear(4, 2).requires_grad_(False)
    with pytest.raises(ValueError, match="swapped"):
        hard_update(online, target)
    assert HardUpdate(1)(1, target, online)  # the documented order works
    assert torch.equal(target.weight, online.weight)


def test_a_rule_sees_target_network_at_s_and_the_taken_action():
    seen = {}

    class Spy:
        uses_target = True

        def __call__(self, online, target, batch, with_stats=False):
            seen["target_at_s"] = target(batch.obs)
            seen["action"] = batch.action
            q = taken(online(batch.obs), batch.action)
            loss = (q - seen["target_at_s"].max(1).values).pow(2).mean()
            return RuleOutput(loss, None, {"spy": loss.detach()} if with_stats else {})

        def priorities(self, online, target, batch):
            return torch.zeros(len(batch))

    agent = DQNAgent(nn.Linear(4, 2), 2, update_rule=Spy())
    result = agent.learn(batch_of(), with_stats=True)
    assert seen["target_at_s"].shape == (8, 2) and seen["action"].shape == (8,)
    assert result.priorities is None and result.stats.spy == pytest.approx(result.stats.loss)


def test_a_rule_without_target_network_gets_none_and_no_sync():
    class NoTarget:
        uses_target = False

        def __call__(self, online, target, batch, with_stats=False):
            assert target is None
            q = taken(online(batch.obs), batch.action)
            return RuleOutput((q - batch.reward).pow(2).mean(), q.detach() - batch.reward, {})

        def priorities(self, online, target, batch):
            return torch.zeros(len(batch))

    agent = DQNAgent(nn.Linear(4, 2), 2, update_rule=NoTarget(), target_updater=HardUpdate(1))
    assert agent.target_network is None
    for _ in range(3):
        agent.learn(batch_of())
    assert agent.num_updates == 3


def test_learn_takes_any_batch_and_update_sends_priorities():
    replay = ReplayBuffer(100, (4,), np.float32, sampler=dqnlib.PrioritizedSampler(seed=0))
    inlet = NStepInlet(replay)
    rng = np.random.default_rng(0)
    for _ in range(50):
        obs = rng.normal(size=(1, 4)).astype(np.float32)
        inlet.add(obs, rng.integers(0, 2, 1), rng.normal(size=1), obs, np.zeros(1, bool),
                   np.zeros(1, bool))  # fmt: skip
    torch.manual_seed(0)
    agent = DQNAgent(nn.Linear(4, 2), 2, replay, batch_size=16)
    agent.update()
    batch = replay.sample(16)
    expected = agent.priorities(batch)  # no gradient, no learning: what an actor would send
    assert agent.num_updates == 1 and expected.shape == (16,) and (expected >= 0).all()
    rule = agent.update_rule
    tensors = agent.tensors(batch, weighted=False)
    direct = rule.priorities(agent.q_network, agent.target_network, tensors)
    np.testing.assert_allclose(expected, direct.abs().numpy())


def test_next_action_mask_is_honoured_by_the_td_rule():
    online = nn.Linear(2, 2, bias=False)
    with torch.no_grad():
        online.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 2.0]]))  # q(s) = (s0, 2 s1)
    batch = TensorBatch(
        obs=torch.tensor([[0.0, 0.0]]), action=torch.tensor([0]), reward=torch.tensor([0.0]),
        discount=torch.tensor([1.0]), next_obs=torch.tensor([[1.0, 1.0]]),
        next_action_mask=torch.tensor([[True, False]]),
    )  # fmt: skip
    target = TDRule().bootstrap(online, online, batch)
    assert target.item() == 1.0  # action 1 (value 2) is not allowed in s'


def test_an_actor_acts_saves_and_loads_and_starts_as_the_agent_of_its_config():
    config = quick_config()
    actor = build_actor(config, OBS, ACTIONS)
    assert isinstance(actor, QActor) and not hasattr(actor, "learn")
    obs = np.random.default_rng(0).normal(size=(3, 4)).astype(np.float32)
    assert actor.act(obs, 0).shape == (3,)
    agent = build_agent(quick_config(), OBS, ACTIONS)
    ours, theirs = list(actor.q_network.parameters()), list(agent.q_network.parameters())
    assert all(map(torch.equal, ours, theirs))  # one config, one seed: the same network
    other = build_actor(quick_config("seed=5"), OBS, ACTIONS)
    assert not all(map(torch.equal, other.q_network.parameters(), ours))
    other.load_state_dict(actor.state_dict())
    np.testing.assert_array_equal(other.predict(obs), actor.predict(obs))
    other.load_state_dict(agent.state_dict())  # an agent's state holds what an actor needs
    np.testing.assert_array_equal(other.predict(obs), agent.predict(obs))


def test_predict_runs_in_eval_mode_and_acting_in_train_mode():
    modes = []

    class Noisy(nn.Module):
        def __init__(self):
            super().__init__()
            self.linear = nn.Linear(4, 2)

        def forward(self, obs):
            modes.append(self.training)
            return self.linear(obs)

    agent = DQNAgent(Noisy(), 2)
    obs = np.zeros((1, 4), np.float32)
    agent.predict(obs)
    agent.act(obs, 0)
    agent.learn(batch_of())
    assert modes[0] is False and all(modes[1:])


def test_torch_random_state_is_part_of_the_agent_state():
    agent = DQNAgent(nn.Linear(4, 2), 2)
    state = agent.state_dict()
    expected = torch.rand(3)
    torch.rand(10)
    agent.load_state_dict(state)
    assert torch.equal(torch.rand(3), expected)


def test_partitioned_batches_say_where_each_row_came_from():
    replay = PartitionedReplay(
        ReplayBuffer(100, (1,), np.float32, seed=0),
        [Partition("failure", 10, share=4, route=route_terminated)],
        seed=0,
    )
    inlet = NStepInlet(replay)
    for t in range(30):
        obs = np.array([[t]], np.float32)
        inlet.add(obs, np.zeros(1, int), np.zeros(1), obs, np.array([t % 10 == 9]),
                   np.zeros(1, bool))  # fmt: skip
    batch = replay.sample(16)
    assert (batch.partition == 1).sum() == 3  # the 3 failures held, main makes up the rest
    np.testing.assert_array_equal(batch.partition == 1, batch.discount == 0)


class _QueueSink:
    """Sends each block of transitions through a queue (picklable)."""

    def __init__(self, queue):
        self.queue = queue

    def extend(self, transitions):
        self.queue.put({k: np.array(v) for k, v in transitions.items()})


def _collect(agent, queue, steps):
    env = make_vec_env("CartPole-v1", 1)
    collector = Collector(env, agent, _QueueSink(queue), n_step=3, gamma=0.9, seed=1)
    collector.start()
    while collector.step_count < steps:
        collector.step()
        if collector.pending_reset.any():
            collector.reset_finished()
    queue.put(None)


def test_a_collector_in_a_child_process_feeds_a_replay_in_the_parent():
    actor = build_actor(quick_config(), OBS, ACTIONS)
    context = mp.get_context("spawn")
    queue = context.Queue()
    child = context.Process(target=_collect, args=(actor, queue, 200))
    child.start()
    replay = ReplayBuffer(1_000, (4,), np.float32, seed=0)
    while (block := queue.get(timeout=120)) is not None:
        replay.extend(block)
    child.join(timeout=60)
    assert child.exitcode == 0
    assert 195 <= len(replay) <= 200  # up to n_step - 1 transitions still in the child's window
    batch = replay.sample(32)
    allowed = np.array([0.0, 0.9, 0.9**2, 0.9**3], np.float32)  # n-step windows of <= 3 steps
    assert np.isin(batch.discount, allowed).all()
    agent = DQNAgent(nn.Linear(4, 2), 2, replay)
    assert agent.update(with_stats=True).loss >= 0


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX only")
def test_registry_names_the_known_parts_in_its_error():
    with pytest.raises(ConfigError, match=r"unknown rule 'nope' \(registered: .*td"):
        build_trainer(quick_config("agent.rule=nope"), progress=False)


class _ReportsLifeLost(gym.Wrapper):
    """CartPole whose step info holds life_lost (False), as the pixel pipelines' does."""

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "life_lost": False}


def _flag_collector(env):
    actor = build_actor(quick_config(), OBS, ACTIONS)
    replay = ReplayBuffer(1_000, (4,), np.float32, seed=0)
    return Collector(env, actor, replay, flag_infos=("life_lost",), seed=0)


def _run_episodes(collector, episodes):
    collector.start()
    while collector.episodes < episodes:
        collector.step()
        if collector.pending_reset.any():
            collector.reset_finished()


def test_a_flag_no_step_info_holds_warns_once_when_the_first_episode_ends():
    collector = _flag_collector(make_vec_env("CartPole-v1", 2))
    collector.start()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        while collector.episodes == 0:
            assert not caught  # nothing before the first episode ends
            collector.step()
            if collector.pending_reset.any():
                collector.reset_finished()
        _run_episodes(collector, 6)
    assert len(caught) == 1
    assert "CartPole-v1's first episode held life_lost" in str(caught[0].message)


def test_a_flag_the_env_reports_gives_no_warning():
    env = gym.vector.SyncVectorEnv(
        [lambda: _ReportsLifeLost(gym.make("CartPole-v1"))] * 2,
        autoreset_mode=gym.vector.AutoresetMode.DISABLED,
    )
    collector = _flag_collector(env)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _run_episodes(collector, 4)
