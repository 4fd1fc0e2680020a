"""Rules over sequences: the unroll in the rule, the loss over the trained steps only,
stored vs zero start states, the priority mix, every rule through the same seam."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from dqnlib import registry
from dqnlib.math.losses import huber_loss
from dqnlib.math.recurrent import sequence_priorities
from dqnlib.math.targets import DQNTarget
from dqnlib.networks import build_q_network
from dqnlib.rules.sequence import SequenceRule
from dqnlib.rules.td import TDRule
from dqnlib.update_rule import TensorBatch

SPACE = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)


def networks(head="q", head_args=None):
    torch.manual_seed(1)
    online = build_q_network(
        SPACE, 2, hidden_sizes=(8,), recurrent="lstm", recurrent_size=5, head=head,
        head_args=head_args,
    )  # fmt: skip
    target = copy.deepcopy(online)
    with torch.no_grad():
        for p in target.parameters():
            p.add_(0.1 * torch.randn_like(p))
    return online, target


def sequences(state=None):
    torch.manual_seed(2)
    return TensorBatch(
        torch.rand(2, 4, 3),
        torch.tensor([[0, 1, 0], [1, 0, 0]]),
        torch.tensor([[9.0, 1.0, 2.0], [0.5, -1.0, 9.0]]),
        torch.tensor([[0.9, 0.9, 0.0], [0.81, 0.9, 0.9]]),
        None,
        mask=torch.tensor([[False, True, True], [True, True, False]]),  # burn-in 1; padded
        state=torch.randn(2, 10) if state is None else state,
        extras={"bootstrap": torch.tensor([[1, 2, 3], [2, 2, 2]])},
    )


def by_hand(online, target, batch):
    """The DQN loss over the trained steps, unrolled one sequence at a time."""
    qs, ys = [], []
    with torch.no_grad():
        for b in range(2):
            h_on = online.unroll(batch.obs[b : b + 1], batch.state[b : b + 1])[0]
            h_tg = target.unroll(batch.obs[b : b + 1], batch.state[b : b + 1])[0]
            for t in range(3):
                if batch.mask[b, t]:
                    qs.append(online.head(h_on[t : t + 1])[0, batch.action[b, t]])
                    boot = batch.extras["bootstrap"][b, t]
                    best = target.head(h_tg[boot : boot + 1]).max()
                    ys.append(batch.reward[b, t] + batch.discount[b, t] * best)
    q, y = torch.stack(qs), torch.stack(ys)
    loss, td = huber_loss(q, y, None)
    return loss, td


def test_the_loss_is_the_one_step_rule_over_the_trained_steps():
    online, target = networks()
    batch = sequences()
    out = SequenceRule(TDRule(DQNTarget()), eta=0.9)(online, target, batch)
    loss, td = by_hand(online, target, batch)
    torch.testing.assert_close(out.loss, loss)
    errors = torch.zeros(2, 3)
    errors[batch.mask] = td.abs()
    torch.testing.assert_close(out.priorities, sequence_priorities(errors, batch.mask, 0.9))


def test_burn_in_and_padding_slots_only_warm_the_state():
    online, target = networks()
    rule = SequenceRule(TDRule(DQNTarget()))
    base = rule(online, target, sequences()).loss
    changed = sequences()
    changed.reward[0, 0], changed.action[0, 0] = -100.0, 1  # burn-in step of sequence 0
    changed.reward[1, 2], changed.action[1, 2] = 100.0, 1  # padding of sequence 1
    assert rule(online, target, changed).loss.item() == pytest.approx(base.item(), abs=1e-7)
    warmed = sequences()
    warmed.obs[0, 0] += 1.0  # what the burn-in sees still moves the state
    assert rule(online, target, warmed).loss.item() != pytest.approx(base.item(), abs=1e-6)


def test_stored_and_zero_start_states_differ_unless_the_stored_one_is_zero():
    online, target = networks()
    stored = SequenceRule(TDRule(DQNTarget()), initial_state="stored")
    zero = SequenceRule(TDRule(DQNTarget()), initial_state="zero")
    batch = sequences()
    assert stored(online, target, batch).loss.item() != pytest.approx(
        zero(online, target, batch).loss.item(), abs=1e-6
    )
    at_zero = sequences(state=torch.zeros(2, 10))
    torch.testing.assert_close(
        stored(online, target, at_zero).loss, zero(online, target, at_zero).loss
    )


def test_gradients_reach_the_core_and_priorities_need_none():
    online, target = networks()
    rule = SequenceRule(TDRule())
    rule(online, target, sequences()).loss.backward()
    assert online.core.cell.weight_hh.grad.abs().sum() > 0
    priorities = rule.priorities(online, target, sequences())
    assert priorities.shape == (2,) and not priorities.requires_grad


@pytest.mark.parametrize(
    ("head", "head_args", "rule", "args"),
    [
        ("categorical", {"atoms": 5, "v_min": -5.0, "v_max": 5.0}, "categorical", {}),
        ("quantile", {"quantiles": 4}, "quantile", {}),
        ("implicit_quantile", {"embedding": 8, "acting_samples": 4}, "implicit_quantile",
         {"n": 4, "n_target": 4}),
        ("q", {}, "munchausen", {}),
        ("q", {}, "td", {"target": "double", "value_rescaling": True}),
    ],
)  # fmt: skip
def test_every_rule_learns_through_the_same_seam(head, head_args, rule, args):
    online, target = networks(head, head_args)
    sequence_rule = SequenceRule(registry.build("rule", rule, args))
    out = sequence_rule(online, target, sequences(), with_stats=True)
    assert torch.isfinite(out.loss)
    out.loss.backward()
    assert online.core.cell.weight_ih.grad.abs().sum() > 0
    assert out.priorities.shape == (2,)


def test_a_batch_of_transitions_is_refused():
    online, target = networks()
    flat = TensorBatch(torch.rand(2, 3), torch.zeros(2), torch.zeros(2), torch.zeros(2), None)
    with pytest.raises(ValueError, match="batch of sequences"):
        SequenceRule(TDRule())(online, target, flat)
    with pytest.raises(ValueError, match="initial_state"):
        SequenceRule(TDRule(), initial_state="random")


def test_a_next_action_mask_keeps_the_target_off_disallowed_actions():
    online, target = networks()
    rule = SequenceRule(TDRule(DQNTarget()))
    free = sequences()
    base = rule(online, target, free).loss
    masked = sequences()
    with torch.no_grad():
        h = target.unroll(masked.obs, masked.state)
        best = target.head(h.flatten(0, 1)).argmax(dim=1).view(2, 4)
    allowed = torch.ones(2, 4, 2, dtype=torch.bool)
    allowed.scatter_(2, best.unsqueeze(2), False)  # the target's argmax, everywhere
    masked.action_mask = masked.next_action_mask = allowed
    assert rule(online, target, masked).loss.item() != pytest.approx(base.item(), abs=1e-6)
