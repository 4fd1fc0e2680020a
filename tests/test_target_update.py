import pytest
import torch
from torch import nn

from dqnlib.target_update import HardUpdate, PolyakUpdate, hard_update, polyak_update


def make_net(seed: int) -> nn.Module:
    torch.manual_seed(seed)
    net = nn.Sequential(nn.Linear(3, 4), nn.BatchNorm1d(4), nn.Linear(4, 2))
    net[1].running_mean.uniform_()  # give buffers distinct values too
    return net


def states_equal(a: nn.Module, b: nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return all(torch.equal(sa[k], sb[k]) for k in sa)


def test_hard_update_copies_parameters_and_buffers_exactly():
    online, target = make_net(0), make_net(1)
    assert not states_equal(online, target)
    hard_update(target, online)
    assert states_equal(online, target)
    # A copy, not shared storage.
    with torch.no_grad():
        online[0].weight.add_(1.0)
    assert not torch.equal(online[0].weight, target[0].weight)


def test_polyak_update_matches_hand_formula_and_copies_buffers():
    online, target = make_net(0), make_net(1)
    before = {k: v.clone() for k, v in target.state_dict().items()}
    polyak_update(target, online, tau=0.1)
    for name, param in target.named_parameters():
        expected = 0.9 * before[name] + 0.1 * online.state_dict()[name]
        torch.testing.assert_close(param.detach(), expected)
    torch.testing.assert_close(target[1].running_mean, online[1].running_mean)


def test_polyak_with_tau_one_is_a_hard_copy():
    online, target = make_net(0), make_net(1)
    polyak_update(target, online, tau=1.0)
    for a, b in zip(target.parameters(), online.parameters(), strict=True):
        torch.testing.assert_close(a, b)


def test_mismatched_modules_rejected():
    with pytest.raises(ValueError, match="same parameters"):
        hard_update(nn.Linear(3, 2), nn.Sequential(nn.Linear(3, 2), nn.Linear(2, 2)))


def run_rule(rule, n: int) -> list[int]:
    """Call the rule after updates 1..n, nudging online before each; return when it fired."""
    online, target = make_net(0), make_net(1)
    fired = []
    for num_updates in range(1, n + 1):
        with torch.no_grad():
            online[0].weight.add_(0.01)
        snapshot = target[0].weight.detach().clone()
        did = rule(num_updates, target, online)
        changed = not torch.equal(snapshot, target[0].weight)
        assert did == changed
        if did:
            fired.append(num_updates)
    return fired


def test_hard_update_fires_exactly_every_period():
    assert run_rule(HardUpdate(3), 10) == [3, 6, 9]
    assert run_rule(HardUpdate(1), 3) == [1, 2, 3]


def test_polyak_update_fires_exactly_every_period():
    assert run_rule(PolyakUpdate(0.5, period=4), 9) == [4, 8]
    assert run_rule(PolyakUpdate(0.5), 3) == [1, 2, 3]


def test_hard_update_rule_leaves_target_equal_to_online():
    online, target = make_net(0), make_net(1)
    assert HardUpdate(2)(2, target, online)
    assert states_equal(online, target)


@pytest.mark.parametrize("period", [0, -1, 1.5, True])
def test_bad_period_rejected(period):
    with pytest.raises(ValueError, match="period"):
        HardUpdate(period)
    with pytest.raises(ValueError, match="period"):
        PolyakUpdate(0.5, period)


@pytest.mark.parametrize("tau", [0.0, -0.1, 1.5])
def test_bad_tau_rejected(tau):
    with pytest.raises(ValueError, match="tau"):
        PolyakUpdate(tau)


def test_tied_parameters_are_averaged_once():
    def tied(value: float) -> nn.Module:
        first = nn.Linear(2, 2, bias=False)
        nn.init.constant_(first.weight, value)
        second = nn.Linear(2, 2, bias=False)
        second.weight = first.weight
        return nn.Sequential(first, second)

    target, online = tied(0.0), tied(1.0)
    polyak_update(target, online, tau=0.5)
    torch.testing.assert_close(target[0].weight, torch.full((2, 2), 0.5))
