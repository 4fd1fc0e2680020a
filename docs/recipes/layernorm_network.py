"""A custom network: any nn.Module mapping observations to [batch, n_actions] Q-values.

Here a LayerNorm torso with the library's dueling head, wired into an agent and a trainer by
hand (no config): the replay, exploration and loop are the library's parts.
"""

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from dqnlib import DQNAgent, DuelingHead, EpsilonGreedy, Linear, QNetwork, ReplayBuffer
from dqnlib.build import make_vec_env
from dqnlib.evaluation import evaluate
from dqnlib.loop import LoopSettings, Trainer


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


torch.set_num_threads(1)  # small networks run fastest on one thread
torch.manual_seed(0)
env = make_vec_env("CartPole-v1", num_envs=2)  # the loop needs a vector env without autoreset
obs_dim, n_actions = env.single_observation_space.shape[0], int(env.single_action_space.n)
network = QNetwork(LayerNormTorso(obs_dim), DuelingHead(64, n_actions))

agent = DQNAgent(
    network,
    n_actions,
    ReplayBuffer(10_000, (obs_dim,), np.float32, num_envs=2, n_step=3, seed=0),
    optimizer=torch.optim.Adam(network.parameters(), lr=1e-3),
    exploration=EpsilonGreedy(Linear(1.0, 0.05, 1_000), seed=1),
    batch_size=32,
)
trainer = Trainer(agent, env, LoopSettings(total_steps=1_000, learning_starts=500), seed=0)
state = trainer.run()
print(f"{state.step} steps, {state.episodes} episodes, {agent.num_updates} updates")
assert agent.num_updates == 1_000 - 500 + 1  # one update per env step once learning starts

returns = evaluate(agent.predict, gym.make("CartPole-v1"), episodes=3, seed=0)
print("greedy returns after 1,000 steps:", returns)
