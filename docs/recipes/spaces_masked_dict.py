"""A Dict observation with an action mask: a key on a line of cells opens the door.

Observation: ``cell`` (Discrete: one-hot encoded), ``has_key`` (MultiBinary) and
``action_mask`` (which of left / right / open is allowed: open only at the door with the
key). The mask is an ordinary observation entry: acting, exploration and the targets honour
it, and so do ``predict`` and the exported file.
"""

import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

from dqnlib import build_trainer
from dqnlib.evaluation import evaluate
from dqnlib.export import export_torchscript, load_torchscript
from dqnlib.presets import resolve_config


class KeyDoor(gym.Env):
    """Cells 0..4: the key lies at 0, the door is at 4, the agent starts at 2. Opening the
    door with the key pays 1 and ends the episode; each step costs 0.02. Best: 2 steps left,
    4 right, open: 1 - 6 x 0.02 = 0.88."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Dict({
            "cell": gym.spaces.Discrete(5),
            "has_key": gym.spaces.MultiBinary(1),
            "action_mask": gym.spaces.MultiBinary(3),
        })  # fmt: skip
        self.action_space = gym.spaces.Discrete(3)  # 0 left, 1 right, 2 open the door

    def _obs(self) -> dict:
        can_open = self.cell == 4 and self.key
        mask = np.array([self.cell > 0, self.cell < 4, can_open], dtype=np.int8)
        return {"cell": self.cell, "has_key": np.array([self.key], np.int8), "action_mask": mask}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cell, self.key, self.t = 2, False, 0
        return self._obs(), {}

    def step(self, action):
        assert self._obs()["action_mask"][action], "the mask is always honoured"
        self.t += 1
        if action == 2:
            return self._obs(), 1.0, True, False, {}
        self.cell += 1 if action == 1 else -1
        self.key = self.key or self.cell == 0
        return self._obs(), -0.02, False, self.t >= 30, {}


if "KeyDoor-v0" not in gym.registry:
    gym.register(id="KeyDoor-v0", entry_point=KeyDoor)


if __name__ == "__main__":
    # Epsilon decays over half the run and the target network syncs every 100 steps: the reward
    # has to travel back 7 steps (door, 4 cells with the key, 2 without) to the start.
    config = resolve_config(
        "KeyDoor-v0", None, seed=0, steps=4_000,
        overrides=["network.hidden_sizes=[32]", "train.learning_starts=200",
                   "exploration.eps_steps=2000", "agent.target_update_period=100",
                   "eval.every_steps=0", "early_stop.threshold=null"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    trainer.run()  # KeyDoor.step asserts that no action the mask forbids is ever taken
    returns = evaluate(trainer.agent.predict, gym.make("KeyDoor-v0"), episodes=2, seed=0)
    print("greedy returns:", returns)
    assert min(returns) >= 0.8  # fetches the key and opens the door (best 0.88; no learning: -0.6)

    # The exported file takes one tensor per entry (names in its metadata) and puts -inf on
    # the Q-values of disallowed actions, so its argmax is always a legal action.
    obs = trainer.collector.obs  # a structured array: one field per entry
    with tempfile.TemporaryDirectory() as folder:
        path = export_torchscript(trainer.agent.q_network, obs, Path(folder) / "keydoor.pt")
        exported, meta = load_torchscript(path)
    print("inputs:", [entry["name"] for entry in meta["observation_entries"]])
