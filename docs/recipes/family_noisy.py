"""NoisyNets: exploration by learned weight noise, epsilon 0, mean weights when evaluating."""

import numpy as np
import torch

import dqnlib
from dqnlib import build_trainer
from dqnlib.networks import noisy_layers

if __name__ == "__main__":
    config = dqnlib.resolve_config(
        "CartPole-v1", "dueling-ddqn-scaled", seed=1, steps=1_500,
        overrides=["network.noisy=true", "exploration.eps_start=0", "exploration.eps_end=0",
                   "eval.every_steps=0", "early_stop.threshold=null"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    agent = trainer.agent
    layer = noisy_layers(agent.q_network)[0]
    obs = np.zeros((1, 4), dtype=np.float32)

    before = layer.noise_out.clone()
    agent.act(obs, step=0)  # each acting step draws a new sample
    assert not torch.equal(before, layer.noise_out)
    drawn = layer.noise_out.clone()
    assert agent.predict(obs).shape == (1,)  # evaluation: mean weights, no new draw
    assert torch.equal(drawn, layer.noise_out)

    state = trainer.run()
    sigma = layer.weight_sigma.abs().mean().item()
    print(f"NoisyNets: {agent.num_updates} updates, {state.episodes} episodes, "
          f"mean |sigma| {sigma:.4f} (started at {0.5 / 128**0.5:.4f})")  # fmt: skip
