"""The rules of dqnlib.rules with tiny table networks: obs[:, 0] indexes a fixed table."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from dqnlib.math.distributions import quantile_huber_loss
from dqnlib.math.munchausen import Munchausen
from dqnlib.rules import (
    CategoricalRule,
    ImplicitQuantileRule,
    LambdaReturnRule,
    MunchausenRule,
    QuantileRule,
)
from dqnlib.update_rule import TensorBatch

LN3 = math.log(3.0)
M = Munchausen(alpha=0.9, temperature=1.0, l0=-1.0)


class TableQ(nn.Module):
    """forward(obs) = q[obs[:, 0]]: [K, A] values."""

    def __init__(self, q):
        super().__init__()
        self.q = nn.Parameter(torch.tensor(q))

    def forward(self, obs):
        return self.q[obs[:, 0].long()]


class TableCategorical(nn.Module):
    """Logits log(p) over ``support``; forward = expected Q."""

    def __init__(self, probs, support=(0.0, 1.0, 2.0)):
        super().__init__()
        self.logits = nn.Parameter(torch.tensor(probs).log())
        self.register_buffer("support", torch.tensor(support))

    def distribution(self, obs):
        return self.logits[obs[:, 0].long()]

    def forward(self, obs):
        return (self.distribution(obs).softmax(-1) * self.support).sum(-1)


class TableQuantile(nn.Module):
    """distribution(obs) = quantiles [B, A, N]; forward = their mean."""

    def __init__(self, values):
        super().__init__()
        self.values = nn.Parameter(torch.tensor(values))

    def distribution(self, obs):
        return self.values[obs[:, 0].long()]

    def forward(self, obs):
        return self.distribution(obs).mean(-1)


class TableImplicit(nn.Module):
    """value(s, a, tau) = base[s, a] + tau; records every taus it is given."""

    def __init__(self, base):
        super().__init__()
        self.base = nn.Parameter(torch.tensor(base))
        self.seen = []

    def distribution(self, obs, taus):
        self.seen.append(taus.clone())
        return self.base[obs[:, 0].long()][:, :, None] + taus[:, None, :]

    def forward(self, obs):
        return self.base[obs[:, 0].long()] + 0.5  # E[tau] = 0.5


def batch(action, reward, discount, obs=0, next_obs=1, **kw):
    """A one-row batch from state ``obs`` to state ``next_obs``."""
    return TensorBatch(
        torch.tensor([[float(obs)]]), torch.tensor([action]), torch.tensor([reward]),
        torch.tensor([discount]), torch.tensor([[float(next_obs)]]), **kw,
    )  # fmt: skip


# ------------------------------------------------------------------ categorical
# Support [0, 1, 2]. Target at s' (state 1): a0 p [0.2, 0.3, 0.5] (E 1.3), a1 p [0.1, 0.1, 0.8]
# (E 1.7): the target's argmax is 1. Online at s': a0 E 1.7 > a1 E 0.3: online argmax is 0.
# r 0.5, d 0.5 -> Tz = [0.5, 1.0, 1.5]:
#   a0: 0.2 -> 0.1|0.1 on z0|z1, 0.3 -> z1, 0.5 -> 0.25|0.25 on z1|z2 = [0.1, 0.65, 0.25]
#   a1: 0.1 -> 0.05|0.05, 0.1 -> z1, 0.8 -> 0.4|0.4                 = [0.05, 0.55, 0.4]
PROJ_A0 = [0.1, 0.65, 0.25]
PROJ_A1 = [0.05, 0.55, 0.4]
THIRD = [1 / 3, 1 / 3, 1 / 3]
CAT_TARGET = TableCategorical([[THIRD, THIRD], [[0.2, 0.3, 0.5], [0.1, 0.1, 0.8]]])
# Online at s (state 0): a0 uniform (E 1), a1 [0.5, 0.25, 0.25] (E 0.75).
CAT_ONLINE = TableCategorical([[THIRD, [0.5, 0.25, 0.25]], [[0.1, 0.1, 0.8], [0.8, 0.1, 0.1]]])


@pytest.mark.parametrize(
    ("double", "next_mask", "expected"),
    [
        (True, None, PROJ_A0),  # a* = online argmax 0, not the target's a1
        (False, None, PROJ_A1),  # a* = target argmax 1
        (True, [[False, True]], PROJ_A1),  # a0 disallowed at s': a* = 1
    ],
)
def test_categorical_target_picks_next_action(double, next_mask, expected):
    """The projected target of a*, chosen by the online net (double) or the target net."""
    mask = None if next_mask is None else torch.tensor(next_mask)
    b = batch(0, 0.5, 0.5, next_action_mask=mask)
    got = CategoricalRule(double=double).target(CAT_ONLINE, CAT_TARGET, b)
    torch.testing.assert_close(got, torch.tensor([expected]))


def test_categorical_loss_kl_and_stats_by_hand():
    """Online p(s, a0) uniform: CE = log 3; KL = sum w log(w / (1/3)).

    Stats: Q(s) = [1, 0*0.5 + 0.25 + 2*0.25 = 0.75] -> mean 0.875, max 1."""
    out = CategoricalRule(double=True)(CAT_ONLINE, CAT_TARGET, batch(0, 0.5, 0.5), True)
    kl = sum(w * math.log(w * 3) for w in PROJ_A0)  # 0.2418
    assert out.loss.item() == pytest.approx(LN3, abs=1e-5)
    assert out.priorities.item() == pytest.approx(kl, abs=1e-5)
    assert out.stats["cross_entropy"].item() == pytest.approx(LN3, abs=1e-5)
    assert out.stats["q_mean_abs"].item() == pytest.approx(0.875, abs=1e-5)
    assert out.stats["q_max_abs"].item() == pytest.approx(1.0, abs=1e-5)


def test_categorical_kl_zero_when_online_equals_target():
    """Online p(s, a0) = the projected target: KL = 0, CE = entropy of the target."""
    online = TableCategorical([[PROJ_A0, THIRD], [[0.1, 0.1, 0.8], [0.8, 0.1, 0.1]]])
    rule = CategoricalRule(double=True)
    prio = rule.priorities(online, CAT_TARGET, batch(0, 0.5, 0.5))
    assert prio.item() == pytest.approx(0.0, abs=1e-6)
    entropy = -sum(w * math.log(w) for w in PROJ_A0)
    assert rule(online, CAT_TARGET, batch(0, 0.5, 0.5)).loss.item() == pytest.approx(entropy)


@settings(max_examples=50, deadline=None)
@given(
    online=st.lists(st.floats(0.01, 1.0), min_size=6, max_size=6),
    target=st.lists(st.floats(0.01, 1.0), min_size=6, max_size=6),
    reward=st.floats(-3, 3),
    discount=st.floats(0, 1),
)
def test_categorical_kl_is_nonnegative(online, target, reward, discount):
    """KL priorities >= 0 for any online / target distributions."""
    on = TableCategorical([[online[:3], online[3:]]] * 2)
    tg = TableCategorical([[target[:3], target[3:]]] * 2)
    prio = CategoricalRule().priorities(on, tg, batch(1, reward, discount))
    assert prio.item() >= -1e-6


# -------------------------------------------------------------------- quantile
# N = 2, tau [0.25, 0.75]. Target at s': a0 [1, 3] (mean 2), a1 [0, 6] (mean 3): argmax 1.
# Online at s': a0 [5, 5] > a1 [0, 0]: argmax 0. Online at s: a0 [0, 3], a1 [-4, -4].
Q_TARGET = TableQuantile([[[0.0, 0.0], [0.0, 0.0]], [[1.0, 3.0], [0.0, 6.0]]])
Q_ONLINE = TableQuantile([[[0.0, 3.0], [-4.0, -4.0]], [[5.0, 5.0], [0.0, 0.0]]])


def test_quantile_target_double_and_plain():
    """r 1, d 0.5: double a*=0 -> 1 + 0.5*[1, 3] = [1.5, 2.5]; plain a*=1 -> [1, 4]."""
    b = batch(0, 1.0, 0.5)
    got = QuantileRule(double=True).target(Q_ONLINE, Q_TARGET, b)
    torch.testing.assert_close(got, torch.tensor([[1.5, 2.5]]))
    got = QuantileRule(double=False).target(Q_ONLINE, Q_TARGET, b)
    torch.testing.assert_close(got, torch.tensor([[1.0, 4.0]]))
    masked_b = batch(0, 1.0, 0.5, next_action_mask=torch.tensor([[False, True]]))
    got = QuantileRule(double=True).target(Q_ONLINE, Q_TARGET, masked_b)
    torch.testing.assert_close(got, torch.tensor([[1.0, 4.0]]))


def test_quantile_loss_by_hand():
    """pred [0, 3], targets [1.5, 2.5]: kappa 1 -> 0.515625, kappa 0 -> 0.75 (see
    test_distributions). Stats: Q(s) = [1.5, -4] -> mean |Q| 2.75, max 4."""
    out = QuantileRule(kappa=1.0)(Q_ONLINE, Q_TARGET, batch(0, 1.0, 0.5), True)
    assert out.loss.item() == pytest.approx(0.515625)
    assert out.priorities.item() == pytest.approx(0.515625)
    assert out.stats["q_mean_abs"].item() == pytest.approx(2.75)
    assert out.stats["q_max_abs"].item() == pytest.approx(4.0)
    out = QuantileRule(kappa=0.0)(Q_ONLINE, Q_TARGET, batch(0, 1.0, 0.5))
    assert out.loss.item() == pytest.approx(0.75)
    # Terminal (d 0): targets [1, 1]; kappa 1: i0 u=1 -> 0.25*0.5; i1 u=-2 -> 0.25*1.5; 0.5.
    out = QuantileRule(kappa=1.0)(Q_ONLINE, Q_TARGET, batch(0, 1.0, 0.0))
    assert out.loss.item() == pytest.approx(0.5)


# --------------------------------------------------------------------- implicit
def iqn_nets():
    online = TableImplicit([[0.0, 2.0], [3.0, 1.0]])
    target = TableImplicit([[0.0, 0.0], [1.0, 4.0]])
    return online, target


def test_implicit_taus_shapes_and_loss_from_the_drawn_taus():
    """Target gets [B, n_target] taus, online [B, n]; loss is the quantile loss over them.

    Target draws first: a* = online argmax at s' = 0 -> targets r + d*(1 + tau')."""
    online, target = iqn_nets()
    rule = ImplicitQuantileRule(n=3, n_target=5, kappa=1.0)
    b = TensorBatch(torch.tensor([[0.0], [0.0]]), torch.tensor([1, 0]), torch.tensor([1.0, 0.0]),
                    torch.tensor([0.5, 0.9]), torch.tensor([[1.0], [1.0]]))  # fmt: skip
    torch.manual_seed(7)
    out = rule(online, target, b, with_stats=True)
    assert [t.shape for t in target.seen] == [(2, 5)]
    assert [t.shape for t in online.seen] == [(2, 3)]
    torch.manual_seed(7)
    tau_target, tau_online = torch.rand(2, 5), torch.rand(2, 3)
    torch.testing.assert_close(target.seen[0], tau_target)
    torch.testing.assert_close(online.seen[0], tau_online)
    wanted = b.reward[:, None] + b.discount[:, None] * (1.0 + tau_target)
    pred = torch.tensor([[2.0], [0.0]]) + tau_online  # base[s, a] + tau
    expected = quantile_huber_loss(pred, wanted, tau_online, 1.0)
    torch.testing.assert_close(out.priorities, expected)
    torch.testing.assert_close(out.loss, expected.mean())
    # Stats are over the n sampled taus: Q(s) = [0, 2] + mean(tau) per row.
    q = torch.tensor([0.0, 2.0]) + tau_online.mean(1, keepdim=True)
    assert out.stats["q_max_abs"].item() == pytest.approx(q.abs().max().item())
    assert out.stats["q_mean_abs"].item() == pytest.approx(q.abs().mean().item())


def test_implicit_seeded_determinism():
    """Same seed -> same loss; another seed -> other taus, another loss."""
    online, target = iqn_nets()
    rule = ImplicitQuantileRule(n=4, n_target=4)
    b = batch(0, 1.0, 0.5)
    losses = []
    for seed in (3, 3, 4):
        torch.manual_seed(seed)
        losses.append(rule(online, target, b).loss.item())
    assert losses[0] == losses[1]
    assert losses[0] != losses[2]


def test_implicit_munchausen_target_by_hand():
    """M-IQN, temperature 1: pi(s') = softmax([1, 4]) (the tau shift cancels), so the soft
    value per target tau is logsumexp([1, 4]) + tau'. target(s) = [0.5, 0.5]: pi = 1/2,
    log pi = -0.693 > l0, bonus 0.9 * ln 0.5. y_j = r + bonus + d * (lse + tau'_j)."""
    online, target = iqn_nets()
    rule = ImplicitQuantileRule(n=2, n_target=3, munchausen=M)
    torch.manual_seed(11)
    got = rule.target(online, target, batch(1, 1.0, 0.5))
    torch.manual_seed(11)
    tau_target = torch.rand(1, 3)
    lse = math.log(math.exp(1.0) + math.exp(4.0))
    expected = 1.0 + 0.9 * math.log(0.5) + 0.5 * (lse + tau_target)
    torch.testing.assert_close(got, expected)


# -------------------------------------------------------------------- munchausen
# temperature 1, alpha 0.9, l0 -1. q'(s) = [ln 3, 0] -> pi = [3/4, 1/4]:
#   a=1: log pi = ln 0.25 = -1.386 < -1 -> clipped, bonus 0.9 * -1 = -0.9
#   a=0: log pi = ln 0.75 = -0.2877      -> bonus 0.9 * ln 0.75 = -0.2589
# q'(s') = [2 + ln 3, 2] -> pi = [3/4, 1/4]; soft value
#   0.75 * (2 + ln 3 - ln 0.75) + 0.25 * (2 - ln 0.25) = 2 + ln 4 (= logsumexp) = 3.3863
M_TARGET = TableQ([[LN3, 0.0], [2.0 + LN3, 2.0]])
M_ONLINE = TableQ([[1.0, -3.0], [0.0, 0.0]])
SOFT = 2.0 + math.log(4.0)


def test_munchausen_soft_value_two_actions():
    """pi(s') = [3/4, 1/4], tau log pi = [ln 0.75, ln 0.25]; r 0, d 1 and pi(a0|s) ~ 1
    (q'(s) = [0, -1000], bonus 0.9 * 0) leave the target = soft value = 2 + ln 4."""
    pi, entropy = M.next_weights(torch.tensor([[2.0 + LN3, 2.0]]))
    torch.testing.assert_close(pi, torch.tensor([[0.75, 0.25]]))
    torch.testing.assert_close(entropy, torch.tensor([[math.log(0.75), math.log(0.25)]]))
    got = M.target(torch.tensor([0.0]), torch.tensor([1.0]), torch.tensor([0]),
                   torch.tensor([[0.0, -1000.0]]), torch.tensor([[2.0 + LN3, 2.0]]))  # fmt: skip
    assert got.item() == pytest.approx(SOFT, abs=1e-5)


def test_munchausen_target_clip_active_and_inactive():
    """r 1, d 0.5: a=1 (clipped) 1 - 0.9 + 0.5*3.3863 = 1.7931;
    a=0 (not clipped) 1 + 0.9*ln 0.75 + 0.5*3.3863 = 2.4342."""
    rule = MunchausenRule(M)
    clipped = rule.target(M_TARGET, batch(1, 1.0, 0.5)).item()
    assert clipped == pytest.approx(1.0 - 0.9 + 0.5 * SOFT, abs=1e-5)
    free = rule.target(M_TARGET, batch(0, 1.0, 0.5)).item()
    assert free == pytest.approx(1.0 + 0.9 * math.log(0.75) + 0.5 * SOFT, abs=1e-5)


def test_munchausen_masks():
    """a0 disallowed at s' (q' 1e6 there): pi = [0, 1], soft value = q'(s', 1) = 2, no NaN.
    a0 disallowed at s: pi(1|s) = 1, bonus 0. Target = 1 + 0 + 0.5 * 2 = 2."""
    target = TableQ([[LN3, 0.0], [1e6, 2.0]])
    pi, entropy = M.next_weights(torch.tensor([[1e6, 2.0]]), torch.tensor([[False, True]]))
    torch.testing.assert_close(pi, torch.tensor([[0.0, 1.0]]))
    torch.testing.assert_close(entropy, torch.tensor([[0.0, 0.0]]))
    mask = torch.tensor([[False, True]])
    b = batch(1, 1.0, 0.5, action_mask=mask, next_action_mask=mask)
    got = MunchausenRule(M).target(target, b)
    assert torch.isfinite(got).all()
    assert got.item() == pytest.approx(2.0)


def test_munchausen_rule_loss_priorities_stats():
    """a=0: Q(s, 0) = 1, y = 2.4342, td 1.4342 > 1 -> Huber 1.4342 - 0.5.
    Stats over Q(s) = [1, -3]: mean |Q| 2, max 3."""
    y = 1.0 + 0.9 * math.log(0.75) + 0.5 * SOFT
    out = MunchausenRule(M)(M_ONLINE, M_TARGET, batch(0, 1.0, 0.5), with_stats=True)
    assert out.priorities.item() == pytest.approx(y - 1.0, abs=1e-5)
    assert out.loss.item() == pytest.approx(y - 1.0 - 0.5, abs=1e-5)
    assert out.stats["q_mean_abs"].item() == pytest.approx(2.0)
    assert out.stats["q_max_abs"].item() == pytest.approx(3.0)
    assert MunchausenRule({"alpha": 0.9, "temperature": 1.0, "l0": -1.0}).munchausen == M
    with pytest.raises(ValueError):
        MunchausenRule()(M_ONLINE, None, batch(0, 1.0, 0.5))


def test_munchausen_rejects_bad_constants():
    """alpha outside [0, 1], temperature <= 0 and l0 >= 0 raise."""
    for kwargs in ({"alpha": 1.5}, {"temperature": 0.0}, {"l0": 0.0}):
        with pytest.raises(ValueError):
            Munchausen(**kwargs)


# ------------------------------------------------------------------ lambda return
def test_lambda_return_rule_reads_extras():
    """Q(s, a=0) = 1, G = 3: mse (3 - 1)^2 = 4, priority 2. Stats over [1, -3]."""
    rule = LambdaReturnRule()
    b = batch(0, 0.0, 0.0, extras={"returns": torch.tensor([3.0])})
    out = rule(M_ONLINE, None, b, with_stats=True)
    assert out.loss.item() == pytest.approx(4.0)
    assert out.priorities.item() == pytest.approx(2.0)
    assert rule.priorities(M_ONLINE, None, b).item() == pytest.approx(2.0)
    assert out.stats["q_mean_abs"].item() == pytest.approx(2.0)
    assert out.stats["q_max_abs"].item() == pytest.approx(3.0)


def test_lambda_return_rule_without_returns_raises():
    """No batch.extras['returns']: ValueError."""
    with pytest.raises(ValueError, match="returns"):
        LambdaReturnRule()(M_ONLINE, None, batch(0, 0.0, 0.0))
