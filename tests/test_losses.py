import pytest
import torch

from dqnlib.math.losses import huber_loss, mse_loss


def test_huber_quadratic_and_linear_regimes():
    q = torch.zeros(3)
    target = torch.tensor([0.5, -2.0, 3.0])
    loss, td_error = huber_loss(q, target)
    # 0.5 * 0.5^2 = 0.125; 1 * (2 - 0.5) = 1.5; 1 * (3 - 0.5) = 2.5
    assert loss.item() == pytest.approx((0.125 + 1.5 + 2.5) / 3)
    torch.testing.assert_close(td_error, target)


def test_huber_delta():
    loss, _ = huber_loss(torch.zeros(2), torch.tensor([1.0, 3.0]), delta=2.0)
    # 0.5 * 1^2 = 0.5; 2 * (3 - 1) = 4
    assert loss.item() == pytest.approx((0.5 + 4.0) / 2)


def test_weights_scale_each_element_before_the_batch_mean():
    q = torch.zeros(3)
    target = torch.tensor([0.5, -2.0, 3.0])
    loss, _ = huber_loss(q, target, torch.tensor([2.0, 0.0, 1.0]))
    assert loss.item() == pytest.approx((2.0 * 0.125 + 0.0 + 2.5) / 3)
    loss, _ = mse_loss(torch.tensor([1.0, 2.0]), torch.tensor([3.0, 1.0]), torch.tensor([0.5, 2.0]))
    assert loss.item() == pytest.approx((0.5 * 4.0 + 2.0 * 1.0) / 2)


def test_mse_values_and_td_error_sign():
    loss, td_error = mse_loss(torch.tensor([1.0, 2.0]), torch.tensor([3.0, 1.0]))
    assert loss.item() == pytest.approx((4.0 + 1.0) / 2)
    torch.testing.assert_close(td_error, torch.tensor([2.0, -1.0]))


@pytest.mark.parametrize("loss_fn", [huber_loss, mse_loss])
def test_gradient_flows_to_q_only_and_td_error_is_detached(loss_fn):
    q = torch.tensor([0.0, 5.0], requires_grad=True)
    target = torch.tensor([3.0, 4.0], requires_grad=True)
    loss, td_error = loss_fn(q, target)
    assert not td_error.requires_grad
    torch.testing.assert_close(td_error, torch.tensor([3.0, -1.0]))
    loss.backward()
    assert target.grad is None
    # Loss falls when q moves toward the target: dL/dq < 0 where target > q.
    assert q.grad[0] < 0 < q.grad[1]
    if loss_fn is huber_loss:  # linear regime (|3| > 1) and edge (|-1| = 1): slopes -1/B, +1/B
        torch.testing.assert_close(q.grad, torch.tensor([-0.5, 0.5]))


@pytest.mark.parametrize("loss_fn", [huber_loss, mse_loss])
def test_no_weights_is_the_same_loss_and_gradient_as_unit_weights(loss_fn):
    target = torch.tensor([0.3, -2.0, 3.0, 1.0])
    results = []
    for weights in (None, torch.ones(4)):
        q = torch.tensor([0.0, 1.0, -1.0, 1.0], requires_grad=True)
        loss, td_error = loss_fn(q, target, weights)
        loss.backward()
        results.append((loss.detach(), td_error, q.grad))
    for unweighted, weighted in zip(*results, strict=True):
        torch.testing.assert_close(unweighted, weighted)


def test_bad_shapes_and_delta_rejected():
    q = torch.zeros(4)
    with pytest.raises(ValueError, match="target"):
        huber_loss(q, torch.zeros(4, 1))
    with pytest.raises(ValueError, match="weights"):
        huber_loss(q, torch.zeros(4), torch.ones(4, 1))
    with pytest.raises(ValueError, match="delta"):
        huber_loss(q, torch.zeros(4), delta=0.0)
    with pytest.raises(ValueError, match="q_taken"):
        mse_loss(torch.zeros(4, 1), torch.zeros(4, 1))
