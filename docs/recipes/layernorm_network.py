"""A custom network: any nn.Module mapping observations to [batch, n_actions] Q-values.

Here a LayerNorm torso with the library's dueling head. Registered as a network factory, it is
named in the config, so the run records it and ``load_model`` (and ``dqnlib eval``) rebuild
it from model.pt; passed as an object to ``build_trainer`` it trains the same way.
"""

import tempfile
from pathlib import Path

import numpy as np
import torch
from torch import nn

import dqnlib
from dqnlib import DuelingHead, QNetwork, build_trainer
from dqnlib.model_io import load_model, save_model


class LayerNormTorso(nn.Module):
    """Linear -> LayerNorm -> ReLU, twice; ``out_features`` tells the head its input size."""

    def __init__(self, in_features: int, hidden: int = 64) -> None:
        super().__init__()
        self.layers = nn.Sequential(
            nn.Linear(in_features, hidden), nn.LayerNorm(hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.LayerNorm(hidden), nn.ReLU(),
        )  # fmt: skip
        self.out_features = hidden

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.layers(obs.float())


def layernorm_network(observation_space, n_actions: int, hidden: int = 64) -> nn.Module:
    """A network factory: (observation space, action count, **args) -> module."""
    torso = LayerNormTorso(observation_space.shape[0], hidden)
    return QNetwork(torso, DuelingHead(hidden, n_actions))


dqnlib.register("network", "layernorm", layernorm_network, replace=True)


if __name__ == "__main__":
    config = dqnlib.resolve_config(
        "CartPole-v1", "ddqn", seed=0, steps=1_500,
        overrides=['network={"name": "layernorm", "args": {"hidden": 32}}', "eval.every_steps=0",
                   "early_stop.threshold=null"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    network = trainer.agent.q_network
    before = [p.detach().clone() for p in network.parameters()]
    state = trainer.run()
    changed = [not torch.equal(a, b) for a, b in zip(before, network.parameters(), strict=True)]
    assert all(changed), "every parameter of the custom network trains"
    print(f"{state.step} steps, {state.episodes} episodes, {trainer.agent.num_updates} updates")

    with tempfile.TemporaryDirectory() as tmp:  # model.pt rebuilds it from the registered name
        space = trainer.env.single_observation_space
        path = save_model(network, trainer.config, Path(tmp) / "model.pt", space)
        loaded, recorded = load_model(path)
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    with torch.no_grad():
        network.eval()
        assert torch.equal(loaded(torch.as_tensor(obs)), network(torch.as_tensor(obs)))
    assert recorded.network.name == "layernorm" and recorded.network.args == {"hidden": 32}
    print("model.pt reloads the layernorm network:", loaded.torso.__class__.__name__)
