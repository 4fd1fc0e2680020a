"""TDRule(fuse_online=True): one online forward over obs and next_obs, the same update."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from dqnlib.math.targets import DoubleDQNTarget, DQNTarget
from dqnlib.networks import build_q_network
from dqnlib.registry import build
from dqnlib.rules import TDRule
from dqnlib.update_rule import TensorBatch

BOX = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
DICT = gym.spaces.Dict(
    {"pos": gym.spaces.Box(-1, 1, (3,), np.float32), "cell": gym.spaces.Discrete(5)}
)


def _batch(space, rows=16, n_actions=3, masks=False, seed=0):
    torch.manual_seed(seed)
    sample = lambda: {  # noqa: E731
        "pos": torch.rand(rows, 3) * 2 - 1, "cell": torch.randint(0, 5, (rows,))
    } if isinstance(space, gym.spaces.Dict) else torch.randn(rows, 4)  # fmt: skip
    mask = torch.rand(rows, n_actions) < 0.6 if masks else None
    return TensorBatch(sample(), torch.randint(0, n_actions, (rows,)), torch.randn(rows),
                       torch.full((rows,), 0.9), sample(), next_action_mask=mask)  # fmt: skip


def _grads(rule, online, target, batch):
    online.zero_grad(set_to_none=True)
    output = rule(online, target, batch, with_stats=True)
    output.loss.backward()
    return output, [p.grad.clone() for p in online.parameters()]


@pytest.mark.parametrize(("space", "dueling", "masks"),
                         [(BOX, False, False), (BOX, True, True), (DICT, True, False)])  # fmt: skip
def test_the_fused_update_equals_the_unfused_one(space, dueling, masks):
    online = build_q_network(space, 3, hidden_sizes=(32, 32), dueling=dueling)
    target = copy.deepcopy(online)
    for p in target.parameters():
        p.data.add_(0.05 * torch.randn_like(p))  # a target that differs from the online net
    batch = _batch(space, masks=masks)
    plain, plain_grads = _grads(TDRule(DoubleDQNTarget()), online, target, batch)
    fused, fused_grads = _grads(TDRule(DoubleDQNTarget(), fuse_online=True), online, target, batch)
    torch.testing.assert_close(fused.loss, plain.loss)
    torch.testing.assert_close(fused.priorities, plain.priorities)
    for name in plain.stats:
        torch.testing.assert_close(fused.stats[name], plain.stats[name])
    for a, b in zip(fused_grads, plain_grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_fusing_runs_the_online_network_once_and_only_when_the_target_needs_it():
    online = build_q_network(BOX, 3, hidden_sizes=(8,))
    target = copy.deepcopy(online)
    calls = []
    online.register_forward_pre_hook(lambda module, args: calls.append(len(args[0])))
    batch = _batch(BOX)
    TDRule(DoubleDQNTarget(), fuse_online=True)(online, target, batch)
    assert calls == [32]  # one call, both halves
    calls.clear()
    TDRule(DoubleDQNTarget())(online, target, batch)
    assert calls == [16, 16]
    calls.clear()
    TDRule(DQNTarget(), fuse_online=True)(online, target, batch)  # DQN: no online next
    assert calls == [16]


def test_the_config_names_it():
    rule = build("rule", "td", {"target": "double", "fuse_online": True})
    assert rule.fuse_online and "fuse_online=True" in repr(rule)
