"""Memory tasks: a bit shown at the first step must be recalled at the last, after a fixed or
random delay. Nothing in the later observations tells the bit, so a memoryless agent scores
0 in expectation (chance), an agent with memory 1."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np


class RecallEnv(gym.Env):
    """Observation ``[cue, query]``: step 0 shows cue = +1 or -1 (the bit), then ``delay - 1``
    blank steps ``[0, 0]``, then the query ``[0, 1]``. The action at the query (0 or 1) ends
    the episode with reward +1 if it names the bit (1 for cue +1), else -1; every other action
    is ignored (reward 0). The delay is ``delay``, or drawn uniformly from ``[delay,
    max_delay]`` at each reset (the env's generator: seeded by ``reset(seed=...)``).

    Args:
        delay: The steps from the cue to the query (>= 1).
        max_delay: The largest delay drawn; None: always ``delay``.

    Raises:
        ValueError: If ``delay`` < 1 or ``max_delay`` < ``delay``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, delay: int = 4, max_delay: int | None = None) -> None:
        if delay < 1:
            raise ValueError(f"delay must be >= 1, got {delay}")
        if max_delay is not None and max_delay < delay:
            raise ValueError(f"max_delay must be >= delay ({delay}), got {max_delay}")
        self.delay, self.max_delay = int(delay), max_delay
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self._bit, self._t, self._query_at = 0, 0, self.delay

    def _obs(self) -> np.ndarray:
        if self._t == 0:
            return np.array([1.0 if self._bit else -1.0, 0.0], dtype=np.float32)
        query = 1.0 if self._t == self._query_at else 0.0
        return np.array([0.0, query], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new bit (and delay).

        Args:
            seed: Seeds the env's generator.
            options: Unused.

        Returns:
            The cue observation and an empty info.
        """
        super().reset(seed=seed)
        self._bit, self._t = int(self.np_random.integers(2)), 0
        high = self.delay if self.max_delay is None else self.max_delay
        self._query_at = int(self.np_random.integers(self.delay, high + 1))
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step; the action counts only at the query.

        Args:
            action: 0 or 1.

        Returns:
            Observation, reward, terminated, truncated (never), info.
        """
        if self._t == self._query_at:
            reward = 1.0 if int(action) == self._bit else -1.0
            return self._obs(), reward, True, False, {}
        self._t += 1
        return self._obs(), 0.0, False, False, {}
