"""A new environment: any gymnasium.Env with a Box observation and Discrete actions.

Register it under an id and every layer above works with it: configs, presets, the trainer
and the CLI (``dqnlib train Corridor-v0 --preset ddqn`` once this module is imported).
"""

import gymnasium as gym
import numpy as np

from dqnlib import build_trainer
from dqnlib.presets import resolve_config


class Corridor(gym.Env):
    """Walk a corridor of ``length`` cells from the left end to the goal at the right end.

    Observation: the one-hot cell. Actions: 0 left, 1 right. Reward: +1 on reaching the goal
    (terminated), -0.01 per other step; episodes are truncated after ``4 * length`` steps.
    """

    def __init__(self, length: int = 6) -> None:
        if length < 2:
            raise ValueError(f"length must be >= 2, got {length}")
        self.length = length
        self.observation_space = gym.spaces.Box(0.0, 1.0, (length,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.position = 0
        self.steps = 0

    def _obs(self) -> np.ndarray:
        return np.eye(self.length, dtype=np.float32)[self.position]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position, self.steps = 0, 0
        return self._obs(), {}

    def step(self, action):
        self.position = int(np.clip(self.position + (1 if action == 1 else -1), 0, self.length - 1))
        self.steps += 1
        terminated = self.position == self.length - 1
        truncated = not terminated and self.steps >= 4 * self.length
        return self._obs(), 1.0 if terminated else -0.01, terminated, truncated, {}


if "Corridor-v0" not in gym.registry:
    gym.register(id="Corridor-v0", entry_point=Corridor)


if __name__ == "__main__":
    config = resolve_config(
        "Corridor-v0", "ddqn", seed=0, steps=1_500,
        overrides=[
            "network.hidden_sizes=[32]", "replay.capacity=2000", "train.learning_starts=200",
            "exploration.eps_steps=800", "agent.target_update_period=100",
            "eval.every_steps=500", "eval.episodes=2",
        ],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()
    cells = np.eye(6, dtype=np.float32)[:-1]  # every cell but the goal
    print("greedy action per cell:", trainer.agent.predict(cells))
    assert (trainer.agent.predict(cells) == 1).all()  # always walk right
