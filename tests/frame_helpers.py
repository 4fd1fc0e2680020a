"""Shared helpers of the frame-storage tests: random frame envs, paired buffers, checks."""

from __future__ import annotations

import importlib.util
import weakref
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import FrameStackObservation

from dqnlib.replay import (
    PrioritizedSampler,
    ReplayBuffer,
)
from dqnlib.replay.frame_storage import FrameStorage
from dqnlib.replay.nstep import NStepAccumulator
from dqnlib.schedules import Constant

STACK = 4
HAS_ATARI = all(importlib.util.find_spec(m) is not None for m in ("ale_py", "cv2"))


class RandomFrames(gym.Env):
    """Random uint8 frames, episodes of random length ending by termination or truncation.

    With `black_every`, every such frame is all black, so identical frames also occur.
    """

    def __init__(
        self, frame_shape: tuple[int, ...], max_length: int, seed: int, black_every: int = 0
    ) -> None:
        self.black_every = black_every
        self.observation_space = spaces.Box(0, 255, frame_shape, np.uint8)
        self.action_space = spaces.Discrete(3)
        self.rng = np.random.default_rng(seed)
        self.max_length = max_length
        self.t = self.length = 0

    def _frame(self) -> np.ndarray:
        if self.black_every and self.t % self.black_every == self.black_every - 1:
            return np.zeros(self.observation_space.shape, np.uint8)
        return self.rng.integers(0, 256, self.observation_space.shape, dtype=np.uint8)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t, self.length = 0, int(self.rng.integers(1, self.max_length + 1))
        return self._frame(), {}

    def step(self, action: int):
        self.t += 1
        done = self.t >= self.length
        terminated = done and bool(self.rng.integers(2))
        return self._frame(), float(self.rng.normal()), terminated, done and not terminated, {}


def vector_steps(
    steps: int,
    *,
    num_envs: int = 2,
    frame_shape: tuple[int, ...] = (3, 4),
    max_length: int = 12,
    seed: int = 0,
    black_every: int = 5,
) -> Iterator[tuple[np.ndarray, ...]]:
    """Step `num_envs` frame-stacked envs; yield (obs, action, reward, next_obs, terminated,
    truncated, draws) per vector step (draws: uniform numbers for choosing subsets)."""
    envs = [
        FrameStackObservation(RandomFrames(frame_shape, max_length, seed + e, black_every), STACK)
        for e in range(num_envs)
    ]
    obs = np.stack([env.reset(seed=seed + e)[0] for e, env in enumerate(envs)])
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.integers(3, size=num_envs)
        results = [env.step(int(a)) for env, a in zip(envs, action, strict=True)]
        next_obs = np.stack([r[0] for r in results])
        reward = np.array([r[1] for r in results])
        terminated = np.array([r[2] for r in results])
        truncated = np.array([r[3] for r in results])
        yield obs, action, reward, next_obs, terminated, truncated, rng.random(num_envs * 16)
        obs = next_obs.copy()
        for e, env in enumerate(envs):
            if terminated[e] or truncated[e]:
                obs[e] = env.reset()[0]


ACCUMULATORS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""The n-step accumulator `collect` feeds each buffer through (see `fed`)."""


def fed(buffer: ReplayBuffer, n_step: int) -> ReplayBuffer:
    """``buffer``, given the accumulator (2 envs, gamma 0.9) that ``collect`` feeds it through."""
    ACCUMULATORS[buffer] = NStepAccumulator(2, n_step, 0.9)
    return buffer


def collect(buffers: list[Any], steps: int, *, keep: float = 1.0, **kw: Any) -> None:
    """Add every vector step of `vector_steps(steps, **kw)` to each buffer (through its
    accumulator, see `fed`).

    `keep` < 1 stores only a random subset of the transitions (as a partition sees them).
    """
    for *step, draws in vector_steps(steps, **kw):
        for buffer in buffers:
            transitions = ACCUMULATORS[buffer].add(*step)
            if transitions is not None:
                mask = draws[: len(transitions["obs"])] < keep
                buffer.extend({k: v[mask] for k, v in transitions.items()})


def pair(capacity: int, n_step: int, frame_shape: tuple[int, ...] = (3, 4), **kw: Any):
    """A ReplayBuffer on FrameStorage and one on ArrayStorage with the same arguments, each
    `fed` with an n-step accumulator."""
    shape = (STACK, *frame_shape)
    storage = FrameStorage(capacity, shape, **kw)
    frames = ReplayBuffer(capacity, shape, np.uint8, storage=storage, **_samplers(0))
    arrays = ReplayBuffer(capacity, shape, np.uint8, **_samplers(0))
    return fed(frames, n_step), fed(arrays, n_step)


def _samplers(seed: int) -> dict[str, Any]:
    return {"sampler": PrioritizedSampler(alpha=0.6, beta=Constant(0.5), seed=seed)}


def assert_same_contents(frames: ReplayBuffer, arrays: ReplayBuffer) -> None:
    assert len(frames) == len(arrays)
    slots = np.arange(len(arrays))
    got, want = frames.storage.get(slots), arrays.storage.get(slots)
    for name in ("obs", "action", "reward", "discount", "next_obs"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    assert got["obs"].dtype == np.uint8 and got["next_obs"].dtype == np.uint8


def assert_pool_invariants(storage: FrameStorage) -> None:
    """Refcounts count the references of stored transitions; no frame is held for nothing."""
    refs = storage._refs[: len(storage)].ravel()
    counts = np.bincount(refs, minlength=storage._high_water)
    np.testing.assert_array_equal(storage._refcount[: storage._high_water], counts)
    assert storage.frames_in_use == np.count_nonzero(counts)


# --- exactness ------------------------------------------------------------------------------
