"""The family's parts combine with the rest: export, PER, the partitioned memory, the guard."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from dqnlib import build_trainer
from dqnlib.export import export_onnx, export_torchscript, load_torchscript, onnx_available
from dqnlib.networks import build_q_network
from dqnlib.presets import resolve_config
from dqnlib.training.divergence import DivergenceGuard

SPACE = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
HEADS = {
    "categorical": {"atoms": 11, "v_min": 0.0, "v_max": 10.0},
    "quantile": {"quantiles": 8},
    "implicit_quantile": {"acting_samples": 4},
}
SHORT = ["eval.every_steps=0", "early_stop.threshold=null", "train.learning_starts=200",
         "network.hidden_sizes=[32]", "checkpoint.every_steps=0"]  # fmt: skip


@pytest.mark.parametrize("noisy", [False, True], ids=["plain", "noisy"])
@pytest.mark.parametrize("head", list(HEADS))
def test_exported_networks_give_the_expected_q_of_eval_mode(tmp_path, head, noisy):
    torch.manual_seed(0)
    net = build_q_network(SPACE, 3, hidden_sizes=(16,), dueling=True, head=head,
                          head_args=HEADS[head], noisy=noisy)  # fmt: skip
    obs = torch.rand(5, 4) * 2 - 1
    expected = net.eval()(obs)
    assert torch.equal(expected, net(obs))  # eval mode is deterministic (fixed fractions, mu)
    loaded, _ = load_torchscript(export_torchscript(net, obs, tmp_path / "q.pt"))
    assert torch.allclose(loaded(obs), expected, atol=1e-5)
    other = torch.rand(2, 4)  # another batch size than the one traced
    assert torch.allclose(loaded(other), net(other), atol=1e-5)
    if onnx_available():
        from dqnlib.export import run_onnx

        path = export_onnx(net, obs, tmp_path / "q.onnx")  # runs the file back and compares
        assert np.allclose(run_onnx(path, other.numpy()), net(other).detach().numpy(), atol=1e-5)


def test_distributional_priorities_reach_the_prioritized_replay():
    config = resolve_config("CartPole-v1", "c51", seed=0, steps=400,
                            overrides=[*SHORT, "replay.sampler=prioritized"])  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    replay = trainer.agent.replay
    batch = replay.sample(64, trainer.state.step)
    expected = trainer.agent.priorities(batch)  # the KL of each row, >= 0
    assert (expected >= 0).all() and expected.std() > 0
    weights = batch.weights
    assert weights.std() > 0  # priorities differ, so importance weights differ


def test_a_quantile_rule_learns_from_the_partitioned_memory():
    part = '[{"name": "failure", "capacity": 500, "share": 8, "route": "terminated"}]'
    config = resolve_config("CartPole-v1", "iqn", seed=0, steps=500,
                            overrides=[*SHORT, f"replay.partitions={part}"])  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    batch = trainer.agent.replay.sample(64, trainer.state.step)
    assert (batch.partition == 1).sum() == 8 and np.all(batch.discount[batch.partition == 1] == 0)
    stats = trainer.agent.update(trainer.state.step, with_stats=True)
    assert np.isfinite(stats.loss) and stats.q_max_abs > 0


def test_the_divergence_guard_reads_the_expected_q_of_a_distributional_head():
    config = resolve_config("CartPole-v1", "qr-dqn", seed=0, steps=1500, overrides=[
        *SHORT, "divergence.reward_bound=0.001", "divergence.patience=1",
        "train.log_every_updates=10", "divergence.action=stop",
    ])  # fmt: skip
    trainer = build_trainer(config, progress=False)
    state = trainer.run()  # bound 2 * 0.001 / (1 - 0.99) = 0.2: soon exceeded
    assert any(isinstance(c, DivergenceGuard) for c in trainer.callbacks)
    assert state.stop and "above the bound 0.2" in state.stop_reason, state.stop_reason
