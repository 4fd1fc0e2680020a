"""R2D2's pure pieces: the value rescaling and its inverse, a rescaled target, the priority mix."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.math.recurrent import (
    RescaledTarget,
    inverse_value_rescale,
    sequence_priorities,
    value_rescale,
)
from dqnlib.math.targets import DoubleDQNTarget, DQNTarget


def test_value_rescale_known_values():
    x = torch.tensor([0.0, 3.0, -8.0, 99.0], dtype=torch.float64)
    expected = [0.0, 1.0 + 0.003, -2.0 - 0.008, 9.0 + 0.099]
    assert value_rescale(x).tolist() == pytest.approx(expected, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_inverse_undoes_the_rescaling(x):
    value = torch.tensor([x], dtype=torch.float64)
    back = inverse_value_rescale(value_rescale(value)).item()
    assert back == pytest.approx(x, rel=1e-9, abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e3, max_value=1e3, allow_nan=False))
def test_rescaling_undoes_the_inverse(y):
    value = torch.tensor([y], dtype=torch.float64)
    assert value_rescale(inverse_value_rescale(value)).item() == pytest.approx(
        y, rel=1e-9, abs=1e-9
    )


def test_the_inverse_needs_a_positive_eps():
    with pytest.raises(ValueError, match="eps must be > 0"):
        inverse_value_rescale(torch.zeros(1), eps=0.0)


def test_a_rescaled_target_bootstraps_in_unscaled_values():
    h = lambda v: math.sqrt(abs(v) + 1) - 1 + 1e-3 * v  # noqa: E731 (v >= 0 here)
    q_next = value_rescale(torch.tensor([[3.0, 8.0]], dtype=torch.float64))
    online = torch.tensor([[1.0, 0.0]], dtype=torch.float64)  # Double picks action 0, not 1
    reward, discount = torch.tensor([1.0], dtype=torch.float64), torch.tensor([0.5])
    dqn = RescaledTarget(DQNTarget())(reward, discount.double(), q_next, None)
    double = RescaledTarget(DoubleDQNTarget())(reward, discount.double(), q_next, online)
    assert dqn.item() == pytest.approx(h(1 + 0.5 * 8), abs=1e-9)
    assert double.item() == pytest.approx(h(1 + 0.5 * 3), abs=1e-9)
    assert RescaledTarget(DoubleDQNTarget()).needs_online_next


def test_priority_mix_over_the_trained_steps():
    td = torch.tensor([[1.0, -3.0, 2.0, 100.0], [5.0, 5.0, 5.0, 5.0], [7.0, 0.0, 0.0, 0.0]])
    mask = torch.tensor([[True, True, True, False], [False] * 4, [True, False, False, False]])
    mixed = sequence_priorities(td, mask, eta=0.9)
    # 0.9 * max(1, 3, 2) + 0.1 * mean(1, 3, 2); no trained step: 0; one step: itself
    assert mixed.tolist() == pytest.approx([0.9 * 3 + 0.1 * 2, 0.0, 7.0])
    assert sequence_priorities(td, mask, eta=0.0)[0].item() == pytest.approx(2.0)
    assert sequence_priorities(td, mask, eta=1.0)[0].item() == pytest.approx(3.0)


def test_priority_mix_refuses_bad_input():
    with pytest.raises(ValueError, match="eta must be in"):
        sequence_priorities(torch.zeros(1, 2), torch.ones(1, 2, dtype=torch.bool), 1.5)
    with pytest.raises(ValueError, match="batch, time"):
        sequence_priorities(torch.zeros(2), torch.ones(2, dtype=torch.bool), 0.9)
