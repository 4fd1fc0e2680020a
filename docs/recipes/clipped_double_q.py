"""A custom target rule: the clipped double-Q target, plugged into DQNAgent."""

import gymnasium as gym
import numpy as np
import torch

from dqnlib import DQNAgent, NStepInlet, ReplayBuffer, build_q_network
from dqnlib.math.targets import TargetRule


class ClippedDoubleQTarget:
    """Double DQN's action choice, valued by the smaller of the two networks' estimates:
    y = r + discount * min(Q_target(s', a*), Q_online(s', a*)), a* = argmax_a Q_online(s', a)."""

    needs_online_next = True  # the agent then also runs the online net on next_obs

    def __call__(self, reward, discount, q_next_target, q_next_online):
        best = q_next_online.argmax(dim=1, keepdim=True)
        value = torch.minimum(q_next_target.gather(1, best), q_next_online.gather(1, best))
        return reward + discount * value.squeeze(1)


if __name__ == "__main__":
    rule = ClippedDoubleQTarget()
    assert isinstance(rule, TargetRule)  # the protocol the agent expects

    # Hand-checked values: the online net picks action 1 in both rows.
    target = rule(
        reward=torch.tensor([1.0, 0.0]),
        discount=torch.tensor([0.5, 0.0]),  # the second transition is terminal
        q_next_target=torch.tensor([[9.0, 2.0], [5.0, 7.0]]),
        q_next_online=torch.tensor([[1.0, 4.0], [0.0, 3.0]]),
    )
    assert torch.allclose(target, torch.tensor([1.0 + 0.5 * 2.0, 0.0]))

    # The agent uses it like the built-in rules.
    obs_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    replay = ReplayBuffer(1_000, (4,), np.float32, seed=0)
    inlet, rng = NStepInlet(replay), np.random.default_rng(0)
    for _ in range(100):
        obs = rng.uniform(-1, 1, (1, 4)).astype(np.float32)
        inlet.add(obs, rng.integers(0, 2, 1), np.ones(1), obs, np.zeros(1, bool), np.zeros(1, bool))
    torch.manual_seed(0)
    agent = DQNAgent(build_q_network(obs_space, 2, hidden_sizes=(32,)), 2, replay, target_rule=rule)
    stats = agent.update(with_stats=True)
    print(f"one update with the clipped double-Q target: loss {stats.loss:.4f}")
