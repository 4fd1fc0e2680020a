import pytest
import torch

from dqnlib.math.targets import (
    DoubleDQNTarget,
    DQNTarget,
    FunctionTarget,
    TargetRule,
    double_dqn_target,
    dqn_target,
)

# Row 0: target argmax is action 1 (5.0), online argmax is action 0 -> evaluated at 1.0.
# Row 1: target argmax is action 2 (4.0), online argmax is action 1 -> evaluated at 0.0.
Q_NEXT_TARGET = torch.tensor([[1.0, 5.0, 2.0], [3.0, 0.0, 4.0]])
Q_NEXT_ONLINE = torch.tensor([[9.0, 0.0, 1.0], [0.0, 8.0, 0.0]])
REWARD = torch.tensor([1.0, -1.0])


def test_dqn_target_bootstraps_from_target_max():
    discount = torch.tensor([0.9, 0.5])
    expected = torch.tensor([1.0 + 0.9 * 5.0, -1.0 + 0.5 * 4.0])
    torch.testing.assert_close(dqn_target(REWARD, discount, Q_NEXT_TARGET), expected)


def test_double_dqn_evaluates_online_argmax_with_target_net():
    discount = torch.tensor([0.9, 0.5])
    expected = torch.tensor([1.0 + 0.9 * 1.0, -1.0 + 0.5 * 0.0])
    got = double_dqn_target(REWARD, discount, Q_NEXT_TARGET, Q_NEXT_ONLINE)
    torch.testing.assert_close(got, expected)
    assert not torch.allclose(got, dqn_target(REWARD, discount, Q_NEXT_TARGET))


def test_terminal_transition_has_no_bootstrap():
    discount = torch.tensor([0.0, 0.0])
    torch.testing.assert_close(dqn_target(REWARD, discount, Q_NEXT_TARGET), REWARD)
    torch.testing.assert_close(
        double_dqn_target(REWARD, discount, Q_NEXT_TARGET, Q_NEXT_ONLINE), REWARD
    )


def test_n_step_discount_is_used_as_given():
    gamma, n = 0.99, 3
    discount = torch.tensor([gamma**n, gamma**n])
    expected = torch.tensor([1.0 + 0.970299 * 5.0, -1.0 + 0.970299 * 4.0])
    torch.testing.assert_close(dqn_target(REWARD, discount, Q_NEXT_TARGET), expected)
    expected_double = torch.tensor([1.0 + 0.970299 * 1.0, -1.0])
    torch.testing.assert_close(
        double_dqn_target(REWARD, discount, Q_NEXT_TARGET, Q_NEXT_ONLINE), expected_double
    )


def test_rule_objects_match_functions_and_declare_needs():
    discount = torch.tensor([0.9, 0.5])
    dqn, double = DQNTarget(), DoubleDQNTarget()
    assert dqn.needs_online_next is False
    assert double.needs_online_next is True
    assert isinstance(dqn, TargetRule) and isinstance(double, TargetRule)
    torch.testing.assert_close(
        dqn(REWARD, discount, Q_NEXT_TARGET, None), dqn_target(REWARD, discount, Q_NEXT_TARGET)
    )
    torch.testing.assert_close(
        double(REWARD, discount, Q_NEXT_TARGET, Q_NEXT_ONLINE),
        double_dqn_target(REWARD, discount, Q_NEXT_TARGET, Q_NEXT_ONLINE),
    )
    with pytest.raises(ValueError, match="q_next_online"):
        double(REWARD, discount, Q_NEXT_TARGET, None)


def test_function_target_adapts_a_plain_function():
    def mean_target(reward, discount, q_next_target, q_next_online):
        return reward + discount * q_next_target.mean(dim=1)

    rule = FunctionTarget(mean_target, needs_online_next=False)
    assert isinstance(rule, TargetRule)
    got = rule(REWARD, torch.tensor([1.0, 1.0]), Q_NEXT_TARGET, None)
    torch.testing.assert_close(got, torch.tensor([1.0 + 8.0 / 3, -1.0 + 7.0 / 3]))


def test_shape_errors_are_clear():
    discount = torch.tensor([0.9, 0.5])
    with pytest.raises(ValueError, match="reward"):
        dqn_target(REWARD.unsqueeze(1), discount, Q_NEXT_TARGET)
    with pytest.raises(ValueError, match="discount"):
        dqn_target(REWARD, discount[:1], Q_NEXT_TARGET)
    with pytest.raises(ValueError, match="q_next_target"):
        dqn_target(REWARD, discount, Q_NEXT_TARGET[:, 0])
    with pytest.raises(ValueError, match="q_next_online"):
        double_dqn_target(REWARD, discount, Q_NEXT_TARGET, Q_NEXT_ONLINE[:, :2])
