"""The offline rules' terms by hand on small tensors: CQL's penalty (on DQN and QR-DQN), BCQ's
threshold and target, REM's convex mix, behaviour cloning's cross-entropy."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

import dqnlib.registry.builtins  # noqa: F401  (the names below)
from dqnlib import registry
from dqnlib.math.offline import (
    bcq_allowed,
    cloning_loss,
    convex_mix,
    convex_weights,
    cql_penalty,
)
from dqnlib.math.targets import DQNTarget
from dqnlib.networks.offline_heads import BCQHead, MultiHead
from dqnlib.rules import QuantileRule, TDRule
from dqnlib.rules.conservative import CQLRule, QuantileCQLRule
from dqnlib.rules.offline import BCQRule, BehaviourCloningRule, REMRule
from dqnlib.update_rule import TensorBatch


class Table(nn.Module):
    """Values by observation index: obs ``[B]`` ints -> ``table[obs]`` (``[B, A, ...]``);
    ``forward`` is ``reduce`` of the distribution (identity for a plain Q-table)."""

    def __init__(self, table: torch.Tensor, reduce=None) -> None:
        super().__init__()
        self.table = nn.Parameter(table.clone().float())
        self.reduce = reduce

    def distribution(self, obs: torch.Tensor) -> torch.Tensor:
        return self.table[obs.long()]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        values = self.distribution(obs)
        return values if self.reduce is None else self.reduce(values)


def batch(action, reward, discount, obs=(0, 1), next_obs=(1, 0)) -> TensorBatch:
    return TensorBatch(
        torch.tensor(obs),
        torch.tensor(action),
        torch.tensor(reward, dtype=torch.float32),
        torch.tensor(discount, dtype=torch.float32),
        torch.tensor(next_obs),
    )


def test_cql_penalty_by_hand():
    q = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    penalty = cql_penalty(q, torch.tensor([0, 1]))
    expected = [math.log(math.e + math.e**2) - 1.0, math.log(2.0)]
    assert penalty.tolist() == pytest.approx(expected, rel=1e-6)


def test_cql_rule_is_td_loss_plus_alpha_times_penalty():
    q = torch.tensor([[1.0, 2.0], [0.5, -1.0]])
    b = batch([0, 1], [1.0, 0.0], [0.5, 0.0])
    online, target = Table(q), Table(q + 1.0)
    # DQN target: y0 = 1 + 0.5 * max(q'[1]) = 1 + 0.5 * 1.5; y1 = 0 (terminal)
    y = torch.tensor([1.0 + 0.5 * 1.5, 0.0])
    x = y - torch.tensor([1.0, -1.0])  # td errors 0.75 and 1.0
    huber = [0.5 * 0.75**2, 0.5 * 1.0**2]
    penalty = [math.log(math.e + math.e**2) - 1.0, math.log(math.exp(0.5) + math.exp(-1.0)) + 1.0]
    for alpha in (0.0, 0.5, 2.0):
        rule = CQLRule(alpha, DQNTarget())
        out = rule(online, target, b, with_stats=True)
        expected = sum(huber) / 2 + alpha * sum(penalty) / 2
        assert out.loss.item() == pytest.approx(expected, rel=1e-6)
        assert out.priorities.tolist() == pytest.approx(x.tolist(), rel=1e-6)
        assert out.stats["cql_penalty"].item() == pytest.approx(sum(penalty) / 2, rel=1e-6)
    td = TDRule(DQNTarget())(online, target, b).loss
    assert CQLRule(0.0, DQNTarget())(online, target, b).loss.item() == pytest.approx(td.item())


def test_cql_penalty_per_branch_summed_by_hand():
    inf = float("inf")
    q = torch.tensor([[[1.0, 2.0, 0.0], [0.5, -1.0, -inf]]])  # branch 1 has 2 actions (padded)
    penalty = cql_penalty(q, torch.tensor([[2, 0]]))
    first = math.log(math.e + math.e**2 + 1.0) - 0.0
    second = math.log(math.exp(0.5) + math.exp(-1.0)) - 0.5
    assert penalty.tolist() == pytest.approx([first + second], rel=1e-6)


def test_branching_cql_is_the_branching_td_loss_plus_the_summed_penalty():
    q = torch.tensor([[[1.0, 2.0], [0.0, 3.0]], [[0.5, 0.5], [-1.0, 1.0]]])  # [S=2, D=2, N=2]
    online, target = Table(q), Table(q * 0.5)
    b = TensorBatch(
        torch.tensor([0, 1]), torch.tensor([[0, 1], [1, 0]]), torch.tensor([1.0, 0.0]),
        torch.tensor([0.9, 0.0]), torch.tensor([1, 0]),
    )  # fmt: skip
    td = TDRule(DQNTarget())(online, target, b)
    penalty = cql_penalty(q, b.action).mean()
    out = CQLRule(0.5, DQNTarget())(online, target, b, with_stats=True)
    assert out.loss.item() == pytest.approx(td.loss.item() + 0.5 * penalty.item(), rel=1e-6)
    assert out.priorities.tolist() == pytest.approx(td.priorities.tolist(), rel=1e-6)


def test_cql_penalty_lowers_the_actions_the_data_never_took():
    online = Table(torch.zeros(2, 3))
    b = batch([0, 0], [0.0, 0.0], [0.0, 0.0])
    loss = CQLRule(1.0)(online, Table(torch.zeros(2, 3)), b).loss
    loss.backward()
    grad = online.table.grad  # descent moves against the gradient
    assert (grad[:, 0] < 0).all() and (grad[:, 1:] > 0).all()


def test_quantile_cql_penalises_the_quantiles_mean():
    values = torch.tensor([[[0.0, 2.0], [1.0, 3.0]], [[1.0, 1.0], [0.0, 0.0]]])  # [B=2, A=2, N=2]
    mean = lambda v: v.mean(-1)  # noqa: E731
    online, target = Table(values, mean), Table(values, mean)
    b = batch([1, 0], [1.0, 0.0], [0.9, 0.0])
    plain = QuantileRule()(online, target, b)
    q = values.mean(-1)  # [[1, 2], [1, 0]]
    penalty = cql_penalty(q, torch.tensor([1, 0]))
    out = QuantileCQLRule(0.7)(online, target, b, with_stats=True)
    assert out.loss.item() == pytest.approx(plain.loss.item() + 0.7 * penalty.mean().item())
    assert out.stats["cql_penalty"].item() == pytest.approx(penalty.mean().item())
    assert QuantileCQLRule(0.0)(online, target, b).loss.item() == pytest.approx(plain.loss.item())


def test_bcq_threshold_by_hand():
    logits = torch.log(torch.tensor([[0.5, 0.3, 0.2], [0.1, 0.1, 0.8]]))
    # relative probabilities: [1, 0.6, 0.4] and [0.125, 0.125, 1]
    assert bcq_allowed(logits, 0.45).tolist() == [[True, True, False], [False, False, True]]
    assert bcq_allowed(logits, 0.1).tolist() == [[True, True, True], [True, True, True]]
    assert bcq_allowed(logits, 0.0).all()
    with pytest.raises(ValueError, match="threshold"):
        bcq_allowed(logits, 1.0)


def test_bcq_head_acts_among_the_allowed_actions_only():
    head = BCQHead(3, 3, threshold=0.45)
    with torch.no_grad():
        head.q.linear.weight.zero_()
        head.q.linear.bias.copy_(torch.tensor([1.0, 2.0, 3.0]))
        head.behaviour.weight.zero_()
        head.behaviour.bias.copy_(torch.log(torch.tensor([0.5, 0.3, 0.2])))
    q = head(torch.zeros(1, 3))
    assert q[0, :2].tolist() == [1.0, 2.0] and q[0, 2] == float("-inf")
    assert q.argmax(1).item() == 1  # the best Q (action 2) is too unlikely under the data


def test_bcq_target_evaluates_the_filtered_argmax_with_the_target_network():
    # distribution [B, A, 2]: (Q, logit); in s'=1 the data never takes action 1
    table = torch.tensor(
        [[[0.0, 0.0], [0.0, 0.0]], [[1.0, 0.0], [5.0, -10.0]]], dtype=torch.float32
    )
    head_forward = lambda v: torch.where(  # noqa: E731
        bcq_allowed(v[..., 1], 0.3), v[..., 0], torch.tensor(float("-inf"))
    )
    online = Table(table, head_forward)
    target_table = table.clone()
    target_table[1, :, 0] = torch.tensor([2.0, 7.0])
    target = Table(target_table, head_forward)
    b = batch([0], [1.0], [0.5], obs=(0,), next_obs=(1,))
    y = BCQRule().bootstrap(online, target, b)
    assert y.item() == pytest.approx(1.0 + 0.5 * 2.0)  # a* = 0 (1 filtered), Q'(s', 0) = 2
    out = BCQRule(logit_penalty=0.0)(online, target, b)
    imitation = math.log(2.0)  # logits (0, 0) in s = 0
    assert out.loss.item() == pytest.approx((2.0 - 0.5) + imitation)  # huber(2 - 0) = 1.5


def test_rem_mix_by_hand():
    heads = torch.tensor([[[1.0, 3.0], [2.0, 0.0]]])  # [B=1, A=2, K=2]
    mixed = convex_mix(heads, torch.tensor([0.25, 0.75]))
    assert mixed.tolist() == [[2.5, 0.5]]
    per_row = convex_mix(heads.repeat(2, 1, 1), torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
    assert per_row.tolist() == [[1.0, 2.0], [3.0, 0.0]]


def test_rem_weights_are_a_seeded_point_of_the_simplex():
    w = convex_weights(5, torch.Generator().manual_seed(3))
    u = torch.rand(5, generator=torch.Generator().manual_seed(3))
    assert w.tolist() == pytest.approx((u / u.sum()).tolist())
    assert (w >= 0).all() and w.sum().item() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="heads"):
        convex_weights(0)


def test_rem_rule_mixes_online_and_target_heads_with_one_draw():
    online = Table(torch.tensor([[[1.0, 3.0], [0.0, 2.0]], [[0.0, 0.0], [0.0, 0.0]]]))
    target = Table(torch.tensor([[[0.0, 0.0], [0.0, 0.0]], [[4.0, 0.0], [1.0, 1.0]]]))
    b = batch([0], [0.5], [0.9], obs=(0,), next_obs=(1,))
    torch.manual_seed(11)
    out = REMRule()(online, target, b)
    torch.manual_seed(11)
    u = torch.rand(2)
    a0, a1 = (u / u.sum()).tolist()
    y = 0.5 + 0.9 * max(4.0 * a0, 1.0)  # max over a' of the mixed target heads
    error = y - (1.0 * a0 + 3.0 * a1)
    huber = 0.5 * error**2 if abs(error) <= 1 else abs(error) - 0.5
    assert out.loss.item() == pytest.approx(huber, rel=1e-5)
    assert out.priorities.item() == pytest.approx(error, rel=1e-5)


def test_multi_head_acts_on_the_heads_mean():
    head = MultiHead(2, 3, heads=4)
    features = torch.randn(5, 2)
    assert head.distribution(features).shape == (5, 3, 4)
    assert torch.allclose(head(features), head.distribution(features).mean(-1))


def test_behaviour_cloning_is_cross_entropy_by_hand():
    logits = torch.log(torch.tensor([[0.25, 0.75], [0.5, 0.5]]))
    assert cloning_loss(logits, torch.tensor([1, 0])).tolist() == pytest.approx(
        [-math.log(0.75), -math.log(0.5)]
    )
    rule = BehaviourCloningRule()
    assert not rule.uses_target
    out = rule(Table(logits), None, batch([1, 0], [0.0, 0.0], [0.0, 0.0]), with_stats=True)
    assert out.loss.item() == pytest.approx((-math.log(0.75) - math.log(0.5)) / 2)
    assert out.stats["accuracy"].item() == pytest.approx(1.0)  # argmax of row 1 is 0 (a tie)


@pytest.mark.parametrize(
    ("rule", "head", "head_args"),
    [("cql", "q", {}), ("quantile_cql", "quantile", {"quantiles": 8}), ("bc", "q", {}),
     ("bcq", "bcq", {"threshold": 0.3}), ("rem", "multi_head", {"heads": 4})],
)  # fmt: skip
def test_registered_rules_name_the_head_they_need(rule, head, head_args):
    from dqnlib.config import ConfigError, config_from_dict

    config = config_from_dict(
        {"agent": {"rule": {"name": rule}}, "network": {"head": head, "head_args": head_args}}
    )
    assert callable(registry.build("rule", config.agent.rule.name, config.agent.rule.args))
    if head != "q":
        with pytest.raises(ConfigError, match=f"needs network.head '{head}'"):
            config_from_dict({"agent": {"rule": {"name": rule}}})
