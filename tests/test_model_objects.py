"""A network given as an object saves, says how it loads, and loads into a module passed in."""

from __future__ import annotations

import pytest
import torch
from torch import nn

import dqnlib
from dqnlib import build_trainer
from dqnlib.cli import main
from dqnlib.model_io import ModelFileError, load_model


class TinyNet(nn.Module):
    """A Q-network of the user's own, never registered."""

    def __init__(self, hidden: int = 16) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.Linear(4, hidden), nn.ReLU(), nn.Linear(hidden, 2))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.body(obs)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    config = dqnlib.resolve_config(
        "CartPole-v1", "ddqn", seed=0, steps=600,
        overrides=["eval.every_steps=0", "early_stop.threshold=null", "train.learning_starts=100"],
    )  # fmt: skip
    run = tmp_path_factory.mktemp("objects") / "run"
    trainer = build_trainer(config, run_dir=run, network=TinyNet(), progress=False)
    with pytest.warns(UserWarning, match=r"given as an object .*network="):
        trainer.run()
    trainer.close()
    return run, trainer.agent.q_network


def test_it_loads_into_the_network_passed_and_says_so_without_one(run_dir):
    path, trained = run_dir[0] / "model.pt", run_dir[1]
    with pytest.raises(ModelFileError, match=r"given as an object \(.*TinyNet\).*network="):
        load_model(path)
    network, config = load_model(path, network=TinyNet())
    assert not network.training and config.network.name.endswith("TinyNet")
    for mine, saved in zip(
        network.state_dict().values(), trained.state_dict().values(), strict=True
    ):
        assert torch.equal(mine, saved)


def test_a_network_of_another_shape_is_refused_naming_the_tensor(run_dir):
    with pytest.raises(ModelFileError, match=r"body.0.bias has shape \(16,\) in the file but "
                       r"\(8,\) in the network given"):  # fmt: skip
        load_model(run_dir[0] / "model.pt", network=TinyNet(hidden=8))


def test_eval_of_such_a_run_is_one_line_naming_network(run_dir, capsys):
    assert main(["eval", str(run_dir[0]), "--episodes", "1"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "network=" in error[0]
