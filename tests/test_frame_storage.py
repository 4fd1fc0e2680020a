"""Tests for dqnlib.replay.frame_storage: exact stacks, n-step, samplers, memory, state."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from frame_helpers import (
    ACCUMULATORS,
    HAS_ATARI,
    STACK,
    assert_pool_invariants,
    assert_same_contents,
    collect,
    fed,
    pair,
)
from gymnasium import spaces
from gymnasium.wrappers import FrameStackObservation

from dqnlib.replay import (
    ArrayStorage,
    NStepInlet,
    ReplayBuffer,
    Storage,
)
from dqnlib.replay.frame_storage import FrameStorage


def test_is_a_storage() -> None:
    assert isinstance(FrameStorage(4, (STACK, 2, 2)), Storage)


@pytest.mark.parametrize(("n_step", "capacity"), [(1, 37), (3, 37), (6, 37), (3, 3)])
def test_stacks_equal_frame_stack_output_across_episodes_and_wrap_around(
    n_step: int, capacity: int
) -> None:
    # capacity 3: frames leave the pool while still in an env's match window (black ones recur)
    frames, arrays = pair(capacity=capacity, n_step=n_step)
    for chunk in range(6):  # 6 x 50 vector steps = 600 transitions through 37 slots
        collect([frames, arrays], 50, seed=chunk)
        assert_same_contents(frames, arrays)
        assert_pool_invariants(frames.storage)


class CountingFrames(gym.Env):
    """Frame t of an episode is a 1x2 image filled with base + t; episodes last 2 steps."""

    observation_space = spaces.Box(0, 255, (1, 2), np.uint8)
    action_space = spaces.Discrete(2)

    def __init__(self) -> None:
        self.base, self.t = -10, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.base, self.t = self.base + 10, 0
        return np.full((1, 2), self.base, np.uint8), {}

    def step(self, action: int):
        self.t += 1
        return np.full((1, 2), self.base + self.t, np.uint8), 0.0, self.t == 2, False, {}


def test_stacks_at_an_episode_boundary_by_hand() -> None:
    env = FrameStackObservation(CountingFrames(), 3)
    buffer = ReplayBuffer(8, (3, 1, 2), np.uint8, storage=FrameStorage(8, (3, 1, 2)))
    inlet = NStepInlet(buffer)
    obs, _ = env.reset()
    for _ in range(4):  # episode 0: frames 0, 1, 2; episode 1: frames 10, 11, 12
        next_obs, _, terminated, _, _ = env.step(0)
        inlet.add(obs[None], [0], [0.0], next_obs[None], [terminated], [False])
        obs = env.reset()[0] if terminated else next_obs
    data = buffer.storage.get(np.arange(4))
    firsts = lambda stacks: stacks[:, :, 0, 0].tolist()  # noqa: E731
    assert firsts(data["obs"]) == [[0, 0, 0], [0, 0, 1], [10, 10, 10], [10, 10, 11]]
    assert firsts(data["next_obs"]) == [[0, 0, 1], [0, 1, 2], [10, 10, 11], [10, 11, 12]]
    assert buffer.storage.frames_in_use == 6  # each distinct frame once


def test_subset_of_transitions_as_a_partition_sees_them() -> None:
    frames, arrays = pair(capacity=25, n_step=3)
    for chunk in range(4):
        collect([frames, arrays], 60, seed=10 + chunk, keep=0.3)
        assert_same_contents(frames, arrays)
        assert_pool_invariants(frames.storage)


def test_prioritized_sampling_matches_array_storage() -> None:
    frames, arrays = pair(capacity=50, n_step=3)
    collect([frames, arrays], 120)
    rng = np.random.default_rng(1)
    for step in range(5):
        a, b = frames.sample(16, step), arrays.sample(16, step)
        for name in ("obs", "action", "reward", "discount", "next_obs", "weights", "indices"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        td = rng.normal(size=16)
        frames.update_priorities(a.indices, td)
        arrays.update_priorities(b.indices, td)


def test_more_transitions_than_capacity_in_one_add_keeps_the_last() -> None:
    storage = FrameStorage(3, (2, 1))
    obs = np.arange(10, dtype=np.uint8).reshape(5, 2, 1)
    slots = storage.add(
        {"obs": obs, "next_obs": obs + 1, "action": np.arange(5),
         "reward": np.zeros(5), "discount": np.ones(5)}
    )  # fmt: skip
    np.testing.assert_array_equal(slots, [0, 1, 2])
    np.testing.assert_array_equal(storage.get(slots)["obs"], obs[2:])
    np.testing.assert_array_equal(storage.get(slots)["action"], [2, 3, 4])
    assert_pool_invariants(storage)


def test_bytes_per_transition_84x84_within_1_1_frames() -> None:
    capacity = 2_000
    storage = FrameStorage(capacity, (STACK, 84, 84))
    buffer = fed(ReplayBuffer(capacity, (STACK, 84, 84), np.uint8, storage=storage), 3)
    # all frames distinct (no black ones), so nothing is saved by chance repeats
    collect([buffer], 1_500, frame_shape=(84, 84), max_length=400, black_every=0)
    assert len(storage) == capacity
    per_transition = storage.nbytes() / len(storage)
    frame = 84 * 84
    assert storage.frame_bytes == frame == 7_056
    # measured ~7,150 B (1.01 frames); array storage keeps 2 x 4 frames = 56,448 B
    assert per_transition <= 1.1 * frame, per_transition
    assert_pool_invariants(storage)


@pytest.mark.skipif(not HAS_ATARI, reason="needs the atari extra (ale-py, opencv)")
def test_beamrider_frames_through_the_pipeline() -> None:
    from dqnlib.wrappers import make_pixel_env

    envs = [make_pixel_env("ALE/BeamRider-v5") for _ in range(2)]
    obs = np.stack([env.reset(seed=i)[0] for i, env in enumerate(envs)])
    frames, arrays = pair(capacity=500, n_step=3, frame_shape=(84, 84))
    rng = np.random.default_rng(0)
    for _ in range(350):  # 700 transitions wrap the 500-slot ring
        action = rng.integers(9, size=2)
        results = [env.step(int(a)) for env, a in zip(envs, action, strict=True)]
        next_obs, reward, terminated, truncated = (
            np.array([r[i] for r in results]) for i in range(4)
        )
        flags = {"life_lost": np.array([r[4]["life_lost"] for r in results])}
        for buffer in (frames, arrays):
            transitions = ACCUMULATORS[buffer].add(
                obs, action, reward, next_obs, terminated, truncated, flags=flags
            )
            if transitions is not None:
                buffer.extend(transitions)
        obs = next_obs.copy()
        for e, env in enumerate(envs):
            if terminated[e] or truncated[e]:
                obs[e] = env.reset()[0]
    assert_same_contents(frames, arrays)
    # measured 0.89 frames per transition on BeamRider (identical frames are kept once too)
    assert frames.storage.nbytes() / len(frames) <= 1.1 * 7_056


def test_pool_grows_when_full() -> None:
    frames, arrays = pair(capacity=30, n_step=2, frame_capacity=1)
    collect([frames, arrays], 80)
    assert_same_contents(frames, arrays)
    assert len(frames.storage._frames) > 30


# --- state ----------------------------------------------------------------------------------


def test_state_dict_round_trip_then_more_adds() -> None:
    frames, arrays = pair(capacity=40, n_step=3)
    collect([frames, arrays], 70, seed=3)
    state = frames.state_dict()
    assert all(isinstance(v, (int, np.ndarray)) for v in state["storage"].values()), (
        "plain data only"
    )
    restored, _ = pair(capacity=40, n_step=3)
    restored.load_state_dict(state)
    ACCUMULATORS[restored].load_state_dict(ACCUMULATORS[frames].state_dict())
    assert_same_contents(restored, arrays)
    collect([restored, arrays], 70, seed=4)  # match windows start empty after loading
    assert_same_contents(restored, arrays)
    assert_pool_invariants(restored.storage)


def test_load_rejects_wrong_frames() -> None:
    storage = FrameStorage(8, (STACK, 3, 4))
    state = FrameStorage(8, (STACK, 2, 2)).state_dict()
    with pytest.raises(ValueError, match="frames of shape"):
        storage.load_state_dict(state)


# --- bad input ------------------------------------------------------------------------------


def test_stack_that_does_not_fit_names_the_sizes() -> None:
    storage = FrameStorage(8, (STACK, 3, 4))
    obs = np.zeros((1, 3, 3, 4), np.uint8)
    with pytest.raises(ValueError, match=r"obs: stacks of shape \(3, 3, 4\).*stack=4.*\(3, 4\)"):
        storage.add(
            {"obs": obs, "next_obs": obs, "action": np.zeros(1),
             "reward": np.zeros(1), "discount": np.zeros(1)}
        )  # fmt: skip


@pytest.mark.parametrize(
    ("kwargs", "error", "name"),
    [
        ({"capacity": 0}, ValueError, "capacity"),
        ({"capacity": 2.0}, TypeError, "capacity"),
        ({"observation_shape": (84,)}, ValueError, "observation_shape"),
        ({"frame_capacity": 0}, ValueError, "frame_capacity"),
        ({"window": 0}, ValueError, "window"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, Any], error: type, name: str) -> None:
    args = {"capacity": 8, "observation_shape": (STACK, 2, 2)} | kwargs
    with pytest.raises(error, match=name):
        FrameStorage(**args)


def test_array_storage_reference_is_what_it_claims() -> None:
    """Guard for the reference: ArrayStorage keeps full stacks (2 x 4 frames per slot)."""
    storage = ArrayStorage(10, (STACK, 84, 84), np.uint8)
    per_slot = sum(a[0].nbytes for a in storage._arrays.values())
    assert per_slot >= 2 * STACK * 7_056
