"""Distributional targets and losses: C51 projection, quantile Huber loss, IQN embeddings."""

import functools
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dqnlib.math.distributions import categorical_projection, quantile_huber_loss, quantile_target
from dqnlib.networks.distributional import cosine_embedding, midpoint_fractions

S3 = torch.tensor([0.0, 1.0, 2.0])  # dz = 1
S4 = torch.tensor([-1.0, 0.0, 1.0, 2.0])  # dz = 1, v_min -1, v_max 2


def project(support, probs, reward, discount):
    return categorical_projection(
        support, torch.tensor(probs), torch.tensor(reward), torch.tensor(discount)
    )


def test_projection_between_atoms_splits_half_half():
    """Tz = 0.5 + 1 * 1 = 1.5 lies halfway between atoms 1 and 2."""
    got = project(S3, [[0.0, 1.0, 0.0]], [0.5], [1.0])
    torch.testing.assert_close(got, torch.tensor([[0.0, 0.5, 0.5]]))


def test_projection_on_an_atom_keeps_all_mass_there():
    """Tz = 1 + 1 * 0 = 1 lands exactly on atom 1."""
    got = project(S3, [[1.0, 0.0, 0.0]], [1.0], [1.0])
    torch.testing.assert_close(got, torch.tensor([[0.0, 1.0, 0.0]]))


def test_projection_non_half_fraction():
    """Tz = 0.25 + 1 = 1.25: 0.75 to atom 1 (distance 0.25), 0.25 to atom 2."""
    got = project(S3, [[0.0, 1.0, 0.0]], [0.25], [1.0])
    torch.testing.assert_close(got, torch.tensor([[0.0, 0.75, 0.25]]))


def test_projection_exactly_on_the_edges():
    """Row 0: Tz = 0 + 1 * (-1) = v_min; row 1: Tz = 0 + 1 * 2 = v_max."""
    probs = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    got = project(S4, probs, [0.0, 0.0], [1.0, 1.0])
    torch.testing.assert_close(got, torch.tensor(probs))


def test_projection_clips_past_the_edges():
    """r = +-5 pushes every shifted atom past the edge: all mass on the edge atom."""
    uniform = [[0.25] * 4, [0.25] * 4]
    got = project(S4, uniform, [5.0, -5.0], [1.0, 1.0])
    torch.testing.assert_close(got, torch.tensor([[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0]]))
    # Partial clipping: r = 1, d = 1 -> Tz = [0, 1, 2, 3 -> 2]; mass 0.25 each.
    got = project(S4, [[0.25] * 4], [1.0], [1.0])
    torch.testing.assert_close(got, torch.tensor([[0.0, 0.25, 0.25, 0.5]]))


def test_projection_terminal_puts_all_mass_around_reward():
    """discount 0: every atom goes to r = 0.5, split between atoms 0 and 1."""
    got = project(S4, [[0.1, 0.2, 0.3, 0.4]], [0.5], [0.0])
    torch.testing.assert_close(got, torch.tensor([[0.0, 0.5, 0.5, 0.0]]))


def test_projection_discount_shrinks_the_distribution():
    """d = 0.5, r = 0: Tz = [-0.5, 0, 0.5, 1]; p = [0.5, 0, 0, 0.5].

    -0.5 -> 0.25 to -1 and 0.25 to 0; 1 -> 0.5 to 1. Mean 0.5 -> 0.25 = 0.5 * 0.5."""
    got = project(S4, [[0.5, 0.0, 0.0, 0.5]], [0.0], [0.5])
    torch.testing.assert_close(got, torch.tensor([[0.25, 0.25, 0.5, 0.0]]))
    torch.testing.assert_close((got * S4).sum(1), torch.tensor([0.25]))


def test_projection_rejects_wrong_probs_shape():
    """probs must be [batch, n_atoms]."""
    with pytest.raises(ValueError, match="probs must be"):
        project(S4, [[0.5, 0.5, 0.0]], [0.0], [1.0])


def prob_rows(n_atoms):
    return st.lists(
        st.lists(st.floats(0.01, 1.0), min_size=n_atoms, max_size=n_atoms), min_size=1, max_size=4
    )


PROJECTION_CASES = {  # drawn_rows' arguments
    "data": st.data(),
    "n_atoms": st.integers(2, 9),
    "v_min": st.floats(-10, 0),
    "width": st.floats(0.5, 20),
}


def drawn_rows(data, n_atoms, v_min, width, dtype):
    """A support on [v_min, v_min + width] and 1-4 rows of probs, rewards and discounts."""
    support = torch.linspace(v_min, v_min + width, n_atoms, dtype=dtype)
    raw = torch.tensor(data.draw(prob_rows(n_atoms)), dtype=dtype)
    b = len(raw)
    reward = data.draw(st.lists(st.floats(-30, 30), min_size=b, max_size=b))
    discount = data.draw(st.lists(st.floats(0, 1), min_size=b, max_size=b))
    as_tensor = functools.partial(torch.tensor, dtype=dtype)
    return support, raw / raw.sum(1, keepdim=True), as_tensor(reward), as_tensor(discount)


@settings(max_examples=50, deadline=None)
@given(**PROJECTION_CASES)
def test_projection_is_a_distribution(data, n_atoms, v_min, width):
    """Any input projects to rows of shape [B, n_atoms], >= 0, summing to 1."""
    support, probs, reward, discount = drawn_rows(data, n_atoms, v_min, width, torch.float32)
    b = len(probs)
    got = categorical_projection(support, probs, reward, discount)
    assert got.shape == (b, n_atoms)
    assert (got >= 0).all()
    torch.testing.assert_close(got.sum(1), torch.ones(b), atol=1e-5, rtol=0)
    # The mean of the projection is the mean of the clipped shifted atoms.
    shifted = (reward[:, None] + discount[:, None] * support).clamp(support[0], support[-1])
    expected = (probs * shifted).sum(1)
    torch.testing.assert_close((got * support).sum(1), expected, atol=1e-4, rtol=1e-4)


@settings(max_examples=50, deadline=None)
@given(**PROJECTION_CASES)
def test_projection_matches_the_closeness_formula(data, n_atoms, v_min, width):
    """The scattered projection equals m_j = sum_i p_i max(0, 1 - |Tz_i - z_j| / dz)."""
    support, probs, reward, discount = drawn_rows(data, n_atoms, v_min, width, torch.float64)
    shifted = (reward[:, None] + discount[:, None] * support).clamp(support[0], support[-1])
    spacing = (support[-1] - support[0]) / (n_atoms - 1)
    closeness = (1 - (shifted[:, :, None] - support[None, None, :]).abs() / spacing).clamp(min=0)
    expected = (probs[:, :, None] * closeness).sum(1)
    got = categorical_projection(support, probs, reward, discount)
    torch.testing.assert_close(got, expected, atol=1e-9, rtol=0)


@settings(max_examples=50, deadline=None)
@given(
    raw=st.lists(st.floats(0.01, 1.0), min_size=4, max_size=4),
    discount=st.floats(0, 1),
    u=st.floats(0, 1),
)
def test_projection_preserves_the_mean_without_clipping(raw, discount, u):
    """On S4, r in [-1 + d, 2 - 2d] keeps r + d*z in [-1, 2]: E = r + d * E[z]."""
    probs = torch.tensor([raw]) / sum(raw)
    lo, hi = -1.0 + discount, 2.0 - 2.0 * discount
    reward = lo + u * (hi - lo)
    got = project(S4, probs.tolist(), [reward], [discount])
    expected = reward + discount * (probs * S4).sum().item()
    assert (got * S4).sum().item() == pytest.approx(expected, abs=1e-5)


# Predicted quantiles [0, 3] at tau [0.25, 0.75]; targets [1.5, 2.5].
# u_ij = t_j - p_i: i=0 -> [1.5, 2.5] (both > 0, weight tau = 0.25);
#                   i=1 -> [-1.5, -0.5] (both < 0, weight 1 - 0.75 = 0.25).
PRED = torch.tensor([[0.0, 3.0]])
TARG = torch.tensor([[1.5, 2.5]])
TAU = torch.tensor([0.25, 0.75])


def test_quantile_loss_kappa_zero_by_hand():
    """kappa 0: i0 0.25*(1.5+2.5)/2 = 0.5; i1 0.25*(1.5+0.5)/2 = 0.25; sum 0.75."""
    got = quantile_huber_loss(PRED, TARG, TAU, kappa=0.0)
    torch.testing.assert_close(got, torch.tensor([0.75]))


def test_quantile_loss_kappa_one_by_hand():
    """kappa 1: L(1.5) = 1.5-0.5 = 1, L(2.5) = 2, L(0.5) = 0.5*0.25 = 0.125.

    i0: 0.25*(1+2)/2 = 0.375; i1: 0.25*(1+0.125)/2 = 0.140625; sum 0.515625."""
    got = quantile_huber_loss(PRED, TARG, TAU, kappa=1.0)
    torch.testing.assert_close(got, torch.tensor([0.515625]))


def test_quantile_loss_kappa_two_divides_by_kappa():
    """kappa 2: L(1.5) = 0.5*2.25/2 = 0.5625, L(2.5) = 2*(2.5-1)/2 = 1.5, L(0.5) = 0.0625.

    i0: 0.25*(0.5625+1.5)/2 = 0.2578125; i1: 0.25*(0.5625+0.0625)/2 = 0.078125."""
    got = quantile_huber_loss(PRED, TARG, TAU, kappa=2.0)
    torch.testing.assert_close(got, torch.tensor([0.3359375]))


def test_quantile_loss_per_row_fractions():
    """[B, N] fractions: row 0 tau [0.25, 0.75], row 1 tau [0.1, 0.9]; kappa 0, one target.

    Row 0: pred [0, 3], t 1.5 -> 0.25*1.5 + 0.25*1.5 = 0.75.
    Row 1: pred [0, 0], t 1 -> 0.1*1 + 0.9*1 = 1.0."""
    pred = torch.tensor([[0.0, 3.0], [0.0, 0.0]])
    targ = torch.tensor([[1.5], [1.0]])
    taus = torch.tensor([[0.25, 0.75], [0.1, 0.9]])
    got = quantile_huber_loss(pred, targ, taus, kappa=0.0)
    torch.testing.assert_close(got, torch.tensor([0.75, 1.0]))


def test_quantile_loss_gradient_pushes_quantiles_towards_targets():
    """Below all targets: d/dp = -tau = -0.25 (|u| > kappa); above all: +(1 - tau) = 0.25."""
    pred = torch.tensor([[-5.0, 9.0]], requires_grad=True)
    targ = torch.tensor([[1.0, 2.0, 3.0]], requires_grad=True)
    quantile_huber_loss(pred, targ, TAU, kappa=1.0).sum().backward()
    torch.testing.assert_close(pred.grad, torch.tensor([[-0.25, 0.25]]))
    assert targ.grad is None  # the target is detached


def test_quantile_loss_rejects_bad_arguments():
    """Negative kappa and mismatched batches raise."""
    with pytest.raises(ValueError, match="kappa"):
        quantile_huber_loss(PRED, TARG, TAU, kappa=-1.0)
    with pytest.raises(ValueError, match="predicted and target"):
        quantile_huber_loss(PRED, torch.zeros(2, 2), TAU)


@settings(max_examples=50, deadline=None)
@given(
    pred=st.lists(st.floats(-10, 10), min_size=1, max_size=5),
    targ=st.lists(st.floats(-10, 10), min_size=1, max_size=5),
    kappa=st.sampled_from([0.0, 0.5, 1.0, 3.0]),
    value=st.floats(-10, 10),
)
def test_quantile_loss_nonnegative_and_zero_at_equality(pred, targ, kappa, value):
    """loss >= 0 always; 0 when every target equals every prediction."""
    taus = midpoint_fractions(len(pred))
    got = quantile_huber_loss(torch.tensor([pred]), torch.tensor([targ]), taus, kappa)
    assert got.item() >= 0
    same = quantile_huber_loss(
        torch.full((1, len(pred)), value), torch.full((1, len(targ)), value), taus, kappa
    )
    assert same.item() == 0.0


def test_quantile_target_by_hand():
    """r + d * theta: [1 + 0.5*2, 1 + 0.5*4] and a terminal row [2, 2]."""
    got = quantile_target(
        torch.tensor([1.0, 2.0]), torch.tensor([0.5, 0.0]), torch.tensor([[2.0, 4.0], [7.0, 9.0]])
    )
    torch.testing.assert_close(got, torch.tensor([[2.0, 3.0], [2.0, 2.0]]))


def test_cosine_embedding_values():
    """cos(pi*i*tau), i = 0..2: tau 0.5 -> [1, 0, -1]; tau 0 -> ones; tau 1 -> [1, -1, 1]."""
    got = cosine_embedding(torch.tensor([0.5, 0.0, 1.0]), 3)
    expected = torch.tensor([[1.0, 0.0, -1.0], [1.0, 1.0, 1.0], [1.0, -1.0, 1.0]])
    torch.testing.assert_close(got, expected, atol=1e-6, rtol=0)


def test_cosine_embedding_broadcasts_batch_of_taus():
    """[B, N] taus -> [B, N, size], entry [b, n, i] = cos(pi * i * taus[b, n])."""
    taus = torch.tensor([[0.1, 0.25, 0.7], [0.3, 0.9, 0.05]])
    got = cosine_embedding(taus, 5)
    assert got.shape == (2, 3, 5)
    for b in range(2):
        for n in range(3):
            for i in range(5):
                want = math.cos(math.pi * i * taus[b, n].item())
                assert got[b, n, i].item() == pytest.approx(want, abs=1e-6)


def test_midpoint_fractions():
    """(2i + 1) / 2n: n = 4 -> [1/8, 3/8, 5/8, 7/8]; n = 1 -> [0.5]."""
    torch.testing.assert_close(midpoint_fractions(4), torch.tensor([0.125, 0.375, 0.625, 0.875]))
    torch.testing.assert_close(midpoint_fractions(1), torch.tensor([0.5]))
