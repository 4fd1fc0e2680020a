import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from dqnlib.networks import (
    DuelingHead,
    MLPTorso,
    NatureCNN,
    QHead,
    QNetwork,
    ScaleInputs,
    SmallCNN,
    bounds_input_scale,
    build_q_network,
)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def test_mlp_torso_shapes_and_flatten():
    torso = MLPTorso(4, (32, 16))
    assert torso.out_features == 16
    assert torso(torch.zeros(5, 4)).shape == (5, 16)
    assert MLPTorso(4)(torch.zeros(3, 2, 2)).shape == (3, 256)


def test_input_scale_multiplies_each_feature_before_the_first_layer():
    factors = torch.tensor([2.0, 0.5, 10.0])
    scaled = MLPTorso(3, (8,), input_scale=[2.0, 0.5, 10.0])
    plain = MLPTorso(3, (8,))
    assert "input_scale" not in plain.state_dict()
    assert torch.equal(scaled.state_dict()["input_scale"], factors)  # saved with the weights
    plain.load_state_dict({k: v for k, v in scaled.state_dict().items() if k != "input_scale"})
    x = torch.randn(5, 3)
    torch.testing.assert_close(scaled(x), plain(x * factors))
    assert torch.equal(MLPTorso(3, (8,), input_scale=4.0).input_scale, torch.full((3,), 4.0))
    from_numpy = MLPTorso(3, (8,), input_scale=np.array([2.0, 0.5, 10.0], np.float32))
    assert torch.equal(from_numpy.input_scale, factors)


@pytest.mark.parametrize(
    "scale, match",
    [([1.0, 2.0], "2 factors; the observation has 3"), ([1.0, 0.0, 1.0], "> 0"),
     ([1.0, float("nan"), 1.0], "> 0"), (-1.0, "> 0"), ([True, 1.0, 1.0], "> 0")],
)  # fmt: skip
def test_bad_input_scale_is_refused(scale, match):
    with pytest.raises(ValueError, match=match):
        MLPTorso(3, (8,), input_scale=scale)


def test_bounds_input_scale_maps_finite_bounds_into_unit_range():
    cartpole = gym.make("CartPole-v1").observation_space  # high: 4.8, inf, 0.41887903, inf
    np.testing.assert_allclose(
        bounds_input_scale(cartpole), [1 / 4.8, 1.0, 1 / 0.41887903, 1.0], rtol=1e-6
    )
    # Asymmetric bounds use the larger magnitude; infinite and zero bounds keep factor 1.
    space = gym.spaces.Box(np.array([-1.2, -0.07, -np.inf, 0.0]), np.array([0.6, 0.07, 1.0, 0.0]))
    np.testing.assert_allclose(bounds_input_scale(space), [1 / 1.2, 1 / 0.07, 1.0, 1.0])
    # uint8 features reach the layers already divided by 255 (scale_inputs): [0, 1], factor 1.
    pixels = gym.spaces.Box(0, np.array([255, 51], dtype=np.uint8), (2,), np.uint8)
    np.testing.assert_allclose(bounds_input_scale(pixels), [1.0, 5.0])
    with pytest.raises(ValueError, match="needs finite bounds"):
        bounds_input_scale(gym.spaces.Box(-np.inf, np.inf, (3,)))


def test_builder_input_scale_bounds_script_and_refusals():
    space = gym.make("CartPole-v1").observation_space
    net = build_q_network(space, 2, dueling=True, input_scale="bounds")
    expected = torch.tensor(bounds_input_scale(space), dtype=torch.float32)
    assert torch.equal(net.torso.input_scale, expected)
    x = torch.randn(6, 4)
    torch.testing.assert_close(torch.jit.script(net)(x), net(x))
    with pytest.raises(ValueError, match="input_scale applies to the MLP torso"):
        build_q_network(gym.spaces.Box(0, 255, (4, 84, 84), np.uint8), 2, input_scale=[1.0])
    with pytest.raises(ValueError, match="factors or 'bounds'"):
        build_q_network(space, 2, input_scale="bound")


def test_saved_model_keeps_its_input_scale(tmp_path):
    from dqnlib.config import config_from_dict
    from dqnlib.model_io import load_model, save_model

    space = gym.make("CartPole-v1").observation_space
    config = config_from_dict({"network": {"dueling": True, "input_scale": "bounds"}})
    net = build_q_network(space, 2, dueling=True, input_scale="bounds")
    loaded, _ = load_model(save_model(net, config, tmp_path / "model.pt", space))
    assert torch.equal(loaded.torso.input_scale, net.torso.input_scale)
    x = torch.randn(5, 4)
    torch.testing.assert_close(loaded(x), net(x))


def test_mlp_builder_output_shape():
    net = build_q_network(gym.spaces.Box(-1.0, 1.0, (4,), np.float32), 2)
    assert isinstance(net, QNetwork) and isinstance(net.torso, MLPTorso)
    assert net(torch.zeros(7, 4)).shape == (7, 2)
    small = build_q_network(gym.spaces.Box(-1.0, 1.0, (4,)), 3, hidden_sizes=(8,))
    assert small.torso.out_features == 8


def test_nature_cnn_on_uint8_frames():
    space = gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
    net = build_q_network(space, 6)
    assert isinstance(net.torso, NatureCNN)
    assert net.torso.layers[-2].in_features == 64 * 7 * 7  # the published conv stack
    obs = torch.from_numpy(np.stack([space.sample() for _ in range(2)]))
    assert net(obs).shape == (2, 6)


def test_small_cnn_on_bool_hwc_minatar_frames():
    space = gym.spaces.Box(0, 1, (10, 10, 4), bool)
    net = build_q_network(space, 5)
    obs = torch.rand(3, 10, 10, 4) > 0.5
    out = net(obs)
    assert out.shape == (3, 5)
    cnn = net.torso[1]
    assert isinstance(cnn, SmallCNN)
    # HWC input is permuted to CHW before the conv.
    torch.testing.assert_close(out, net.head(cnn(obs.permute(0, 3, 1, 2).float())))


def test_chw_layout_detected_and_override():
    chw = build_q_network(gym.spaces.Box(0, 1, (4, 10, 10)), 3)
    assert isinstance(chw.torso, SmallCNN)  # no permutation
    assert chw(torch.zeros(2, 4, 10, 10)).shape == (2, 3)
    forced = build_q_network(gym.spaces.Box(0, 1, (10, 10, 10)), 3, channels_last=False)
    assert isinstance(forced.torso, SmallCNN)


def test_uint8_is_scaled_to_unit_range():
    for net, shape in [
        (build_q_network(gym.spaces.Box(0, 255, (4, 84, 84), np.uint8), 3), (2, 4, 84, 84)),
        (build_q_network(gym.spaces.Box(0, 255, (6,), np.uint8), 3), (2, 6)),
    ]:
        as_uint8 = net(torch.full(shape, 255, dtype=torch.uint8))
        torch.testing.assert_close(as_uint8, net(torch.ones(shape)))
        assert not torch.allclose(as_uint8, net(torch.full(shape, 255.0)))


def test_scale_inputs_dtypes():
    scale = ScaleInputs()
    torch.testing.assert_close(
        scale(torch.tensor([0, 51, 255], dtype=torch.uint8)), torch.tensor([0.0, 0.2, 1.0])
    )
    torch.testing.assert_close(scale(torch.tensor([True, False])), torch.tensor([1.0, 0.0]))
    x = torch.tensor([0.5, 3.0])
    assert scale(x) is x


@pytest.mark.parametrize(
    ("space", "named"),
    [
        (gym.spaces.Text(5), "Text"),
        (gym.spaces.Graph(gym.spaces.Box(0, 1, (2,)), None), "Graph"),
        (gym.spaces.Sequence(gym.spaces.Discrete(2)), "Sequence"),
        (gym.spaces.Dict({"a": gym.spaces.Text(3)}), "Text"),
        (gym.spaces.Box(0, 1, (3, 4)), "shape"),
        (gym.spaces.Box(0, 1, (2, 3, 4, 5)), "shape"),
    ],
    ids=["text", "graph", "sequence", "dict-of-text", "box2d", "box4d"],
)
def test_unsupported_spaces_rejected_by_name(space, named):
    with pytest.raises(TypeError, match=rf"{named}.*supported: Box .*Dict/Tuple"):
        build_q_network(space, 2)


def test_explicit_mlp_flattens_any_box():
    net = build_q_network(gym.spaces.Box(0, 1, (3, 4)), 2, torso="mlp")
    assert net(torch.zeros(5, 3, 4)).shape == (5, 2)


def test_bad_builder_arguments():
    box = gym.spaces.Box(0, 1, (4,))
    with pytest.raises(ValueError, match="n_actions"):
        build_q_network(box, 0)
    with pytest.raises(ValueError, match="torso"):
        build_q_network(box, 2, torso="resnet")
    with pytest.raises(ValueError, match="aggregator"):
        build_q_network(box, 2, dueling=True, dueling_aggregator="sum")
    with pytest.raises(ValueError, match="height and width"):
        NatureCNN(4, 20, 20)
    with pytest.raises(ValueError, match="hidden_sizes"):
        MLPTorso(4, (0,))


@pytest.mark.parametrize("hidden", [None, 16])
def test_dueling_mean_advantages_have_zero_mean(hidden):
    head = DuelingHead(8, 4, hidden=hidden, aggregator="mean")
    features = torch.randn(6, 8)
    value, advantage = head.streams(features)
    assert value.shape == (6, 1) and advantage.shape == (6, 4)
    q = head(features)
    centred = q - value
    torch.testing.assert_close(centred.mean(dim=1), torch.zeros(6), atol=1e-6, rtol=0)
    torch.testing.assert_close(centred, advantage - advantage.mean(dim=1, keepdim=True))
    assert not torch.allclose(q, value + advantage)  # the raw sum would be wrong


def test_dueling_max_advantages_have_zero_max():
    head = DuelingHead(8, 4, aggregator="max")
    features = torch.randn(6, 8)
    value, advantage = head.streams(features)
    centred = head(features) - value
    torch.testing.assert_close(centred.amax(dim=1), torch.zeros(6), atol=1e-6, rtol=0)
    torch.testing.assert_close(centred, advantage - advantage.amax(dim=1, keepdim=True))


@pytest.mark.parametrize("aggregator", ["mean", "max"])
def test_dueling_gradients_reach_both_streams(aggregator):
    head = DuelingHead(8, 3, hidden=16, aggregator=aggregator)
    head(torch.randn(4, 8))[:, 0].sum().backward()
    for stream in (head.value, head.advantage):
        assert stream[0].weight.grad is not None
        assert stream[0].weight.grad.abs().sum() > 0


def test_builder_dueling_head():
    net = build_q_network(gym.spaces.Box(0, 1, (4,)), 3, dueling=True, dueling_aggregator="max")
    assert isinstance(net.head, DuelingHead) and net.head.aggregator == "max"
    assert isinstance(build_q_network(gym.spaces.Box(0, 1, (4,)), 3).head, QHead)


def test_qnetwork_composes_any_modules():
    net = QNetwork(nn.Flatten(), nn.Linear(6, 2))
    x = torch.randn(3, 2, 3)
    torch.testing.assert_close(net(x), net.head(x.flatten(1)))
