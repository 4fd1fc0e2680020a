"""A custom sampler: draw only from the `window` most recently written slots."""

from collections.abc import Mapping
from typing import Any

import numpy as np

from dqnlib.replay import NStepInlet, ReplayBuffer, Sampler


class RecentSampler:
    """Uniform over the last `window` slots the storage wrote (a sliding-window replay)."""

    uses_priorities = False  # update_priorities changes nothing: learners skip computing them
    uniform = False  # it must hear about every add (on_add), and draws with its own generator

    def __init__(self, window: int, seed: int | None = None) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.window = window
        self.recent = np.empty(0, dtype=np.int64)
        self.rng = np.random.default_rng(seed)

    def on_add(self, indices: np.ndarray) -> None:
        kept = self.recent[~np.isin(self.recent, indices)]  # an overwritten slot moves up
        self.recent = np.concatenate([kept, np.asarray(indices, np.int64)])[-self.window :]

    def sample(self, size: int, batch_size: int, step: int = 0) -> tuple[np.ndarray, np.ndarray]:
        picks = self.rng.integers(0, len(self.recent), batch_size)
        return self.recent[picks], np.ones(batch_size, dtype=np.float32)

    def update_priorities(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """No priorities."""

    def state_dict(self) -> dict[str, Any]:
        return {"recent": self.recent.copy(), "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.recent = np.asarray(state["recent"], dtype=np.int64)
        self.rng.bit_generator.state = state["rng"]


if __name__ == "__main__":
    sampler = RecentSampler(window=3, seed=0)
    assert isinstance(sampler, Sampler)  # the protocol every sampler follows
    buffer = ReplayBuffer(8, (1,), np.float32, sampler=sampler)
    inlet = NStepInlet(buffer)  # raw env steps in (a Collector does this for the envs it steps)
    for t in range(10):  # observation t, reward t: the buffer wraps around after 8
        obs = np.array([[t]], np.float32)
        inlet.add(
            obs, np.zeros(1, int), np.array([t]), obs + 1, np.zeros(1, bool), np.zeros(1, bool)
        )
    batch = buffer.sample(32)
    assert set(batch.reward.tolist()) == {7.0, 8.0, 9.0}, batch.reward  # only the last three
    print("sampled rewards:", sorted(set(batch.reward.tolist())))
