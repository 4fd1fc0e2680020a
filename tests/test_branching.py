"""MultiDiscrete actions through action branching (Tavakoli et al. 2018)."""

import gymnasium as gym
import numpy as np
import pytest
import space_envs  # noqa: F401  (registers dqnlib-test/Dials-v0)
import torch
from learning_seeds import seed
from torch import nn

from dqnlib import build_trainer
from dqnlib.config import ConfigError
from dqnlib.envs.make import EnvError, check_spaces, make_env
from dqnlib.evaluation import evaluate
from dqnlib.exploration import epsilon_greedy, greedy
from dqnlib.export import export_torchscript, load_torchscript
from dqnlib.math.targets import DoubleDQNTarget, DQNTarget
from dqnlib.model_io import load_model, save_model
from dqnlib.networks import BranchingHead
from dqnlib.presets import resolve_config
from dqnlib.rules import TDRule
from dqnlib.update_rule import TensorBatch

DIALS = "dqnlib-test/Dials-v0"
QUICK = ["eval.every_steps=0", "train.learning_starts=200", "replay.capacity=5000",
         "network.hidden_sizes=[32]", "early_stop.threshold=null", "network.dueling=true",
         "exploration.eps_steps=2000"]  # fmt: skip


def test_the_branching_head_by_hand():
    head = BranchingHead(2, [2, 3], dueling=True)
    with torch.no_grad():
        head.value.weight.copy_(torch.tensor([[1.0, 0.0]]))
        head.value.bias.zero_()
        head.advantages[0].weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
        head.advantages[1].weight.copy_(torch.tensor([[1.0, 1.0], [2.0, 0.0], [0.0, 0.0]]))
        for stream in head.advantages:
            stream.bias.zero_()
    q = head(torch.tensor([[2.0, 4.0]]))
    # V = 2; branch 0: A = (2, 4), mean 3 -> Q = (1, 3); branch 1: A = (6, 4, 0), mean 10/3.
    expected = torch.tensor([[[1.0, 3.0, float("-inf")], [2 + 6 - 10 / 3, 2 + 4 - 10 / 3,
                                                          2 - 10 / 3]]])  # fmt: skip
    torch.testing.assert_close(q, expected)
    assert greedy(q).tolist() == [[1, 0]]


class Fixed(nn.Module):
    """A 'network' returning fixed Q-values per row index (obs is the row index)."""

    def __init__(self, values: torch.Tensor) -> None:
        super().__init__()
        self.values = values
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.values[obs.long()] * self.scale


def test_branch_mean_targets_and_per_branch_losses_by_hand():
    online_q = torch.tensor([[[1.0, 5.0], [2.0, 0.0]], [[0.0, 1.0], [3.0, 4.0]]])
    target_q = torch.tensor([[[7.0, 3.0], [1.0, 9.0]], [[2.0, 6.0], [8.0, 5.0]]])
    batch = TensorBatch(
        obs=torch.tensor([0, 1]), action=torch.tensor([[1, 0], [0, 1]]),
        reward=torch.tensor([1.0, 0.0]), discount=torch.tensor([0.5, 1.0]),
        next_obs=torch.tensor([0, 1]),
    )  # fmt: skip
    online, target = Fixed(online_q), Fixed(target_q)
    # Double: online argmax per branch of row 0 is (1, 0) -> target (3, 1), mean 2;
    # row 1: (1, 1) -> target (6, 5), mean 5.5.
    double = TDRule(DoubleDQNTarget()).bootstrap(online, target, batch)
    torch.testing.assert_close(double, torch.tensor([1 + 0.5 * 2, 0 + 5.5]))
    # DQN: target max per branch: row 0 (7, 9) -> 8; row 1 (6, 8) -> 7.
    plain = TDRule(DQNTarget()).bootstrap(online, target, batch)
    torch.testing.assert_close(plain, torch.tensor([1 + 0.5 * 8, 7.0]))
    out = TDRule(DQNTarget(), loss=lambda q, y, w: (((q - y) ** 2).mean(), q - y))(
        online, target, batch, with_stats=True
    )
    # Q(s, a) per branch: row 0 (5, 2) against 5; row 1 (0, 4) against 7.
    torch.testing.assert_close(out.loss, torch.tensor((0 + 9 + 49 + 9) / 4))
    torch.testing.assert_close(out.priorities, torch.tensor([(0 + 3) / 2, (7 + 3) / 2]))
    assert out.stats["q_max_abs"].item() == 5.0


def test_padded_branches_are_never_chosen_nor_drawn():
    q = torch.tensor([[[0.0, 1.0, 2.0], [3.0, 0.5, float("-inf")]]]).repeat(4000, 1, 1)
    real = np.isfinite(q.numpy())
    actions = epsilon_greedy(q, 1.0, np.random.default_rng(0), mask=real)
    assert actions.shape == (4000, 2)
    assert set(actions[:, 0]) == {0, 1, 2} and set(actions[:, 1]) == {0, 1}
    assert abs((actions[:, 1] == 1).mean() - 0.5) < 0.03
    assert (
        epsilon_greedy(q[:3], 0.0, np.random.default_rng(0), mask=real[:3]).tolist() == [[2, 0]] * 3
    )


def test_multidiscrete_spaces_are_checked():
    obs = gym.spaces.Box(-1, 1, (2,))
    assert check_spaces(obs, gym.spaces.MultiDiscrete([3, 4])) == (3, 4)
    with pytest.raises(EnvError, match="1-D nvec"):
        check_spaces(obs, gym.spaces.MultiDiscrete([[2, 2], [2, 2]]))
    masked = gym.spaces.Dict({"x": obs, "action_mask": gym.spaces.MultiBinary(3)})
    with pytest.raises(EnvError, match="masks apply to Discrete actions"):
        check_spaces(masked, gym.spaces.MultiDiscrete([3, 4]))
    with pytest.raises(EnvError, match="DiscretizeAction"):
        check_spaces(obs, gym.spaces.Box(-1, 1, (2,)))


@pytest.mark.parametrize(
    ("preset", "message"), [("c51", "head 'categorical' has no branching form"),
                            ("m-dqn", "agent.rule 'munchausen' has no branching form"),
                            ("pqn", "no branching form")],
)  # fmt: skip
def test_rules_without_a_branching_form_are_refused_by_name(preset, message):
    config = resolve_config(DIALS, preset, steps=100, overrides=QUICK)
    with pytest.raises((ConfigError, ValueError), match=message):
        build_trainer(config, progress=False)


@pytest.mark.long
@pytest.mark.learning
def test_dials_reach_the_optimum_and_the_model_saves_loads_and_exports(tmp_path):
    """Two dials (3 and 4 settings, the first starting at -1): greedy sets both right on
    every held-out episode, 4.0; the saved model and the TorchScript file act the same.
    6,000 steps: every one of seeds 0-9 is right on all 10 episodes (at 4,000 seed 5 set
    one dial wrong in one)."""
    config = resolve_config(DIALS, None, seed=seed(0), steps=6000, overrides=QUICK)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    env = make_env(DIALS)
    assert evaluate(trainer.agent.predict, env, 10, seed=3) == [4.0] * 10
    space = trainer.env.single_observation_space
    save_model(trainer.agent.q_network, trainer.config, tmp_path / "model.pt", space)
    network, _ = load_model(tmp_path / "model.pt")
    obs = np.array([[-1, 0], [0, 1 / 3], [1, 1]], np.float32)
    expected = trainer.agent.predict(obs)
    assert greedy(network(torch.as_tensor(obs))).tolist() == expected.tolist()
    assert (expected + np.array([-1, 0])).tolist() == [[-1, 0], [0, 1], [1, 3]]
    module, meta = load_torchscript(export_torchscript(network, obs, tmp_path / "q.pt"))
    assert meta["action_branches"] == [3, 4]
    assert greedy(module(torch.as_tensor(obs))).tolist() == expected.tolist()


def test_a_box_action_env_discretised_per_dimension_trains():
    """gymnasium's DiscretizeAction(multidiscrete=True) turns Pendulum's torque into one
    branch of 5 settings; the replay keeps actions of shape (1,)."""
    env = gym.wrappers.DiscretizeAction(gym.make("Pendulum-v1"), bins=5, multidiscrete=True)
    if "dqnlib-test/PendulumBranches-v0" not in gym.registry:
        gym.register(
            "dqnlib-test/PendulumBranches-v0",
            entry_point=lambda: gym.wrappers.DiscretizeAction(
                gym.make("Pendulum-v1"), bins=5, multidiscrete=True
            ),
        )
    assert isinstance(env.action_space, gym.spaces.MultiDiscrete)
    config = resolve_config("dqnlib-test/PendulumBranches-v0", None, steps=400, overrides=QUICK)
    trainer = build_trainer(config, progress=False)
    trainer.run()
    assert trainer.replay.sample(8).action.shape == (8, 1)
