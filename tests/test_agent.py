"""DQNAgent: composition, acting, the update step, pluggable parts, space checks."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from dqnlib.agents import DQNAgent, clip_grad_norm
from dqnlib.builders import EnvError, build_agent, check_spaces
from dqnlib.config import config_from_dict
from dqnlib.math.losses import huber_loss
from dqnlib.replay import NStepInlet, PrioritizedSampler, ReplayBuffer, UniformSampler
from dqnlib.schedules import Constant
from dqnlib.target_update import HardUpdate

OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)


def filled_replay(sampler=None, n=200, seed=0):
    rng = np.random.default_rng(seed)
    replay = ReplayBuffer(1000, (3,), np.float32, sampler=sampler or UniformSampler(0))
    inlet = NStepInlet(replay, gamma=0.9)
    for _ in range(n):
        obs = rng.normal(size=(1, 3)).astype(np.float32)
        inlet.add(obs, rng.integers(0, 2, 1), rng.normal(size=1), obs + 0.1,
                   rng.random(1) < 0.1, np.zeros(1, bool))  # fmt: skip
    return replay


def same(params_a, params_b):
    return all(torch.equal(a, b) for a, b in zip(list(params_a), list(params_b), strict=True))


class TinyNet(nn.Module):
    """Not a QNetwork: any module mapping obs -> [B, n_actions] must do."""

    def __init__(self):
        super().__init__()
        self.linear = nn.Linear(3, 2)

    def forward(self, x):
        return self.linear(x)


def test_any_module_works_and_update_changes_only_the_online_network():
    torch.manual_seed(0)
    agent = DQNAgent(TinyNet(), 2, filled_replay(), target_updater=HardUpdate(1000))
    before = [p.clone() for p in agent.q_network.parameters()]
    target_before = [p.clone() for p in agent.target_network.parameters()]
    stats = agent.update(with_stats=True)
    assert agent.num_updates == 1
    assert any(
        not torch.equal(a, b) for a, b in zip(before, agent.q_network.parameters(), strict=True)
    )
    assert all(
        torch.equal(a, b)
        for a, b in zip(target_before, agent.target_network.parameters(), strict=True)
    )
    assert stats.loss > 0 and stats.q_max_abs >= stats.q_mean_abs >= 0
    assert agent.update() is None


def test_target_network_copied_exactly_at_the_period():
    agent = DQNAgent(TinyNet(), 2, filled_replay(), target_updater=HardUpdate(3))
    for expected_copy in (False, False, True):
        agent.update()
        same = all(
            torch.equal(a, b)
            for a, b in zip(
                agent.q_network.parameters(), agent.target_network.parameters(), strict=True
            )
        )
        assert same is expected_copy, agent.num_updates


def test_custom_target_rule_is_used():
    calls = []

    class HalfRule:
        needs_online_next = True

        def __call__(self, reward, discount, q_next_target, q_next_online):
            calls.append(q_next_online.shape)
            return (
                reward + 0.5 * discount * torch.minimum(q_next_target, q_next_online).max(1).values
            )

    agent = DQNAgent(TinyNet(), 2, filled_replay(), target_rule=HalfRule(), batch_size=16)
    agent.update()
    assert calls == [torch.Size([16, 2])]


def test_prioritized_replay_gets_priorities_from_the_update():
    sampler = PrioritizedSampler(alpha=1.0, beta=Constant(1.0), eps=1e-6, seed=0)
    replay = filled_replay(sampler)
    agent = DQNAgent(TinyNet(), 2, replay, batch_size=32)
    first = replay.state_dict()
    agent.update()
    after = replay.state_dict()
    assert not np.array_equal(_priorities(first), _priorities(after))


def _priorities(state):
    found = []

    def walk(node):
        if isinstance(node, dict):
            for value in node.values():
                walk(value)
        elif isinstance(node, np.ndarray) and node.dtype.kind == "f":
            found.append(node.ravel())

    walk(state)
    return np.concatenate(found)


def test_act_and_predict_are_batched():
    config = config_from_dict({"exploration": {"eps_start": 0.0, "eps_end": 0.0}})
    agent = build_agent(config, OBS, gym.spaces.Discrete(4), num_envs=5)
    obs = np.zeros((5, 3), np.float32)
    assert agent.act(obs, step=0).shape == (5,)
    np.testing.assert_array_equal(agent.act(obs, step=0), agent.predict(obs))


def test_continuous_actions_are_refused_naming_the_space():
    with pytest.raises(EnvError, match=r"action space Box.*Discrete"):
        check_spaces(OBS, gym.spaces.Box(-1, 1, (2,)))
    with pytest.raises(EnvError, match="observation space Text"):
        check_spaces(gym.spaces.Dict({"a": OBS, "b": gym.spaces.Text(4)}), gym.spaces.Discrete(2))
    assert check_spaces(gym.spaces.Dict({"a": OBS}), gym.spaces.Discrete(2, start=5)) == 2
    mask = gym.spaces.MultiBinary(3)
    with pytest.raises(EnvError, match=r"'action_mask' has shape \(3,\); .* 2 actions"):
        check_spaces(gym.spaces.Dict({"a": OBS, "action_mask": mask}), gym.spaces.Discrete(2))


def test_bad_hyperparameters_are_named():
    with pytest.raises(ValueError, match="batch_size"):
        DQNAgent(TinyNet(), 2, filled_replay(), batch_size=0)
    with pytest.raises(ValueError, match="grad_clip_norm"):
        DQNAgent(TinyNet(), 2, filled_replay(), grad_clip_norm=-1.0)


@pytest.mark.parametrize("max_norm", [0.5, 1e6])
def test_clip_grad_norm_matches_torch_above_and_below_the_limit(max_norm):
    torch.manual_seed(0)
    ours, theirs = nn.Linear(5, 3), nn.Linear(5, 3)
    theirs.load_state_dict(ours.state_dict())
    x = torch.randn(7, 5)
    for net in (ours, theirs):
        net(x).square().sum().backward()
    norm = clip_grad_norm(list(ours.parameters()), max_norm)
    expected = nn.utils.clip_grad_norm_(theirs.parameters(), max_norm)
    assert torch.allclose(norm, expected)
    for a, b in zip(ours.parameters(), theirs.parameters(), strict=True):
        assert torch.allclose(a.grad, b.grad)
    total = torch.linalg.vector_norm(torch.cat([p.grad.flatten() for p in ours.parameters()]))
    assert torch.isclose(total, torch.clamp(norm, max=max_norm), rtol=1e-5)


def test_flush_denormal_setting_is_applied_by_the_trainer_builder():
    from dqnlib.builders import apply_cpu_settings

    def denormal() -> float:  # 1e-30 * 1e-10 is below float32's smallest normal (1.2e-38)
        return (torch.tensor([1e-30]) * 1e-10).item()

    try:
        apply_cpu_settings(config_from_dict({"flush_denormal": True, "torch_threads": None}))
        assert denormal() == 0.0
        torch.set_flush_denormal(False)
        apply_cpu_settings(config_from_dict({"flush_denormal": False, "torch_threads": None}))
        assert denormal() > 0.0
    finally:
        torch.set_flush_denormal(False)


def test_the_thread_setting_limits_torch_and_numpys_blas_alike():
    from threadpoolctl import threadpool_info, threadpool_limits

    from dqnlib.builders import apply_cpu_settings

    def blas_threads() -> set[int]:
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    torch_before = torch.get_num_threads()
    with threadpool_limits(user_api="blas"):  # restores numpy's BLAS threads on exit
        threadpool_limits(2, user_api="blas")
        try:
            apply_cpu_settings(config_from_dict({"torch_threads": 1}))
            assert torch.get_num_threads() == 1 and blas_threads() == {1}
            threadpool_limits(2, user_api="blas")
            unchanged = blas_threads()  # {2}, or what this machine's BLAS allows
            apply_cpu_settings(config_from_dict({"torch_threads": None}))  # null: left alone
            assert blas_threads() == unchanged
        finally:
            torch.set_num_threads(torch_before)


def test_update_skips_priorities_only_for_replays_that_say_they_do_not_use_them():
    class Counting:
        def __init__(self, replay, uses):
            self.replay, self.uses_priorities, self.calls = replay, uses, 0

        def sample(self, batch_size, step=0):
            return self.replay.sample(batch_size, step)

        def update_priorities(self, indices, td_errors):
            self.calls += 1

    for uses, calls in ((False, 0), (True, 3)):
        replay = Counting(filled_replay(), uses)
        agent = DQNAgent(TinyNet(), 2, replay, batch_size=8)
        for _ in range(3):
            agent.update()
        assert replay.calls == calls
    assert filled_replay().uses_priorities is False
    assert filled_replay(PrioritizedSampler(seed=0)).uses_priorities is True


def test_the_loss_gets_importance_weights_only_from_prioritized_replays():
    seen = []

    def spy(q_taken, target, weights=None):
        seen.append(weights)
        return huber_loss(q_taken, target, weights)

    for sampler in (UniformSampler(0), PrioritizedSampler(beta=Constant(1.0), seed=0)):
        DQNAgent(TinyNet(), 2, filled_replay(sampler), loss_fn=spy, batch_size=8).update()
    assert seen[0] is None
    assert isinstance(seen[1], torch.Tensor) and seen[1].shape == (8,) and seen[1].max() == 1.0


def test_each_update_starts_from_fresh_gradients_for_every_optimized_parameter():
    """Gradients do not pile up across updates, for the network's parameters and for any
    other tensor the optimizer steps (a learnable temperature a research rule adds)."""
    torch.manual_seed(0)
    network = TinyNet()
    extra = nn.Parameter(torch.zeros(()))
    optimizer = torch.optim.SGD([*network.parameters(), extra], lr=0.0)  # lr 0: grads only
    replay = filled_replay()
    agent = DQNAgent(network, 2, replay, optimizer=optimizer)
    batch = agent.tensors(replay.sample(32, 0), weighted=False)
    agent.learn(batch)
    first = [p.grad.clone() for p in network.parameters()]
    extra.grad = torch.ones(())  # as if left over from a rule's last step
    agent.learn(batch)
    for grad, again in zip(first, network.parameters(), strict=True):
        assert grad.abs().sum() > 0
        torch.testing.assert_close(again.grad, grad)  # the same, not twice
    assert extra.grad is None


class CountingSGD(torch.optim.SGD):
    calls = 0

    def zero_grad(self, set_to_none=True):
        CountingSGD.calls += 1
        super().zero_grad(set_to_none)


def test_an_optimizer_with_its_own_zero_grad_gets_it_called():
    network = TinyNet()
    agent = DQNAgent(network, 2, filled_replay(), optimizer=CountingSGD(network.parameters(), 0.1))
    agent.update(0)
    agent.update(1)
    assert CountingSGD.calls == 2
