"""FrameStorage parts in the partitioned memory: the same batches as the array block."""

from __future__ import annotations

import numpy as np
import pytest
from frame_helpers import (
    STACK,
    assert_pool_invariants,
    vector_steps,
)

from dqnlib.replay import (
    NStepInlet,
    Partition,
    PartitionedReplay,
    PrioritizedSampler,
    ReplayBuffer,
    route_terminated,
)
from dqnlib.replay.frame_storage import FrameStorage
from dqnlib.schedules import Constant

# --- partitioned memory ---------------------------------------------------------------------

FIELDS = ("obs", "action", "reward", "discount", "next_obs", "weights", "indices")


def partitioned(main_storage: str, part_storage: str, prioritized: str) -> PartitionedReplay:
    """Main + a death partition (terminated) + a big-reward partition, on the storages asked
    for ("frames" or "arrays"); `prioritized` names the part drawn by priority."""
    shape = (STACK, 3, 4)

    def storage(kind: str, capacity: int) -> FrameStorage | None:
        return FrameStorage(capacity, shape) if kind == "frames" else None

    def sampler(part: str) -> PrioritizedSampler | None:
        if part != prioritized:
            return None
        return PrioritizedSampler(alpha=0.6, beta=Constant(0.5), seed=4)

    main = ReplayBuffer(
        40, shape, np.uint8, seed=3, storage=storage(main_storage, 40), sampler=sampler("main")
    )
    parts = [
        Partition("death", 8, 3, route=route_terminated, sampler=sampler("death"),
                  storage=storage(part_storage, 8)),
        Partition("big", 6, 0.25, route=lambda t: t["reward"] > 1.0,
                  storage=storage(part_storage, 6)),
    ]  # fmt: skip
    memory = PartitionedReplay(main, parts, seed=5)
    return memory, NStepInlet(memory, num_envs=2, n_step=3, gamma=0.9)


@pytest.mark.parametrize("prioritized", ["death", "main"])
@pytest.mark.parametrize("kinds", [("frames", "frames"), ("arrays", "frames")])
def test_partitioned_on_frame_storage_samples_what_the_array_block_samples(
    kinds: tuple[str, str], prioritized: str
) -> None:
    frames, frames_in = partitioned(*kinds, prioritized)
    arrays, arrays_in = partitioned("arrays", "arrays", prioritized)
    assert frames._block is None and arrays._block is not None  # own storages vs one block
    for *step, _ in vector_steps(150, seed=7):
        frames_in.add(*step)
        arrays_in.add(*step)
    levels = frames.fill_levels()
    assert levels == arrays.fill_levels() and levels["death"] == 8 and levels["big"] == 6
    rng = np.random.default_rng(1)
    for step in range(6):
        a, b = frames.sample(16, step), arrays.sample(16, step)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        part = np.searchsorted(frames._ends, a.indices, side="right")
        assert np.bincount(part, minlength=3).tolist() == [9, 3, 4]
        assert np.all(a.discount[part == 1] == 0.0)  # deaths: terminated, no bootstrap
        assert np.all(a.reward[part == 2] > 1.0)
        assert a.obs.dtype == np.uint8 and a.obs.shape == (16, STACK, 3, 4)
        td = rng.normal(size=16)
        frames.update_priorities(a.indices, td)
        arrays.update_priorities(b.indices, td)
    for storage in frames._storages[1 if kinds[0] == "arrays" else 0 :]:
        assert_pool_invariants(storage)


def test_partitioned_frame_storage_state_round_trip() -> None:
    buffer, inlet = partitioned("frames", "frames", "death")
    for *step, _ in vector_steps(80, seed=2):
        inlet.add(*step)
    restored, _ = partitioned("frames", "frames", "death")
    restored.load_state_dict(buffer.state_dict())
    a, b = buffer.sample(16, 3), restored.sample(16, 3)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_partition_storage_errors_name_the_storage() -> None:
    shape = (STACK, 3, 4)

    def main() -> ReplayBuffer:
        return ReplayBuffer(10, shape, np.uint8, storage=FrameStorage(10, shape))

    with pytest.raises(TypeError, match="give it a storage"):
        PartitionedReplay(main(), [Partition("death", 4, 1, route=route_terminated)])
    with pytest.raises(ValueError, match="storage: capacity 5 != capacity 4"):
        Partition("death", 4, 1, route=route_terminated, storage=FrameStorage(5, shape))
    with pytest.raises(TypeError, match="storage must be a Storage"):
        Partition("death", 4, 1, route=route_terminated, storage=np.zeros(4))  # type: ignore[arg-type]
    shared = FrameStorage(4, shape)
    with pytest.raises(ValueError, match="already used"):
        PartitionedReplay(
            main(),
            [Partition(name, 4, 1, route=route_terminated, storage=shared) for name in "ab"],
        )
    full = FrameStorage(4, shape)
    obs = np.zeros((1, *shape), np.uint8)
    full.add({"obs": obs, "next_obs": obs, "action": np.zeros(1, np.int64),
              "reward": np.zeros(1), "discount": np.ones(1)})  # fmt: skip
    with pytest.raises(ValueError, match="storage must be empty"):
        PartitionedReplay(main(), [Partition("a", 4, 1, route=route_terminated, storage=full)])


# --- memory ---------------------------------------------------------------------------------
