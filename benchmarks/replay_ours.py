"""dqnlib replay runners: uniform, prioritized and partitioned memories (API in docs/contract)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.harness import Measurement, Trial, require
from benchmarks.harness import timed_rate as _rate
from benchmarks.replay_data import BATCH_SIZE, OBS_DIM, Transitions, td_errors


def _replay() -> Any:
    return require("dqnlib.replay")


def _steps(data: Transitions, keys: int = 0) -> list[tuple[tuple, dict]]:
    """Per-step (args, kwargs) for NStepInlet.add with num_envs=1; `keys` > 0 cycles a key."""
    return [
        (
            (data.obs[i : i + 1], data.action[i : i + 1], data.reward[i : i + 1],
             data.next_obs[i : i + 1], data.terminated[i : i + 1], data.truncated[i : i + 1]),
            {"key": np.array([i % keys])} if keys else {},
        )
        for i in range(len(data))
    ]  # fmt: skip


def make_buffer(
    capacity: int, prioritized: bool = False, seed: int = 0, backend: str = "auto"
) -> Any:
    """A dqnlib ReplayBuffer for obs dim 4 with a uniform or prioritized sampler.

    `backend` is the prioritized sampler's sum tree ("auto": numba when installed).
    """
    replay = _replay()
    if prioritized:
        sampler = replay.PrioritizedSampler(alpha=0.6, beta=0.4, seed=seed, backend=backend)
    else:
        sampler = replay.UniformSampler(seed=seed)
    return replay.ReplayBuffer(capacity, (OBS_DIM,), np.float32, sampler=sampler)


def make_partitioned(capacity: int, parts: int, seed: int = 0) -> Any:
    """Main memory plus `parts - 1` keyed partitions, each with capacity // parts and share 1/parts.

    Steps added with key k (k = 1 .. parts-1) go to partition k; key 0 goes to the main memory.
    """
    replay = _replay()
    size = capacity // parts
    partitions = [
        replay.Partition(
            f"part{k}", size, share=1 / parts, key=k, sampler=replay.UniformSampler(seed=seed + k)
        )
        for k in range(1, parts)
    ]
    main = replay.ReplayBuffer(
        size, (OBS_DIM,), np.float32, sampler=replay.UniformSampler(seed=seed)
    )
    return replay.PartitionedReplay(main, partitions, main_key=0)


def fill(memory: Any, data: Transitions, keys: int = 0) -> None:
    """Add every transition, one step per call (untimed preparation; routes partition keys)."""
    inlet = _replay().NStepInlet(memory)
    for args, kwargs in _steps(data, keys):
        inlet.add(*args, **kwargs)


def fill_bulk(buffer: Any, data: Transitions, gamma: float = 0.99, chunk: int = 8192) -> None:
    """Write 1-step transitions straight to a ReplayBuffer with `extend` (fast, untimed)."""
    discount = (gamma * (1.0 - data.terminated)).astype(np.float32)
    for start in range(0, len(data), chunk):
        part = slice(start, start + chunk)
        buffer.extend(
            {
                "obs": data.obs[part],
                "action": data.action[part],
                "reward": data.reward[part],
                "discount": discount[part],
                "next_obs": data.next_obs[part],
            }
        )


def spread_priorities(buffer: Any, seed: int = 2) -> None:
    """Give every stored slot a random priority, so the sum tree is not flat."""
    rng = np.random.default_rng(seed)
    size = len(buffer)
    for start in range(0, size, 4096):
        indices = np.arange(start, min(start + 4096, size), dtype=np.int64)
        buffer.update_priorities(indices, rng.exponential(1.0, len(indices)))


def ours_add(capacity: int, data: Transitions) -> Callable[[], Trial]:
    """Raw steps through NStepInlet.add into a ReplayBuffer (uniform sampler), one step of one
    env per call (the 0.2 ``ReplayBuffer.add``)."""

    def setup() -> Trial:
        make_buffer(16)
        steps = _steps(data)

        def trial(_: int) -> Measurement:
            inlet = _replay().NStepInlet(make_buffer(capacity))

            def body() -> None:
                for args, kwargs in steps:
                    inlet.add(*args, **kwargs)

            return Measurement({"adds_per_s": _rate(len(steps), body)})

        return trial

    return setup


def ours_sample(
    capacity: int,
    data: Transitions,
    samples: int,
    prioritized: bool = False,
    backend: str = "auto",
) -> Callable[[], Trial]:
    """sample(64); prioritized also calls update_priorities(batch.indices, |td|)."""

    def setup() -> Trial:
        buffer = make_buffer(capacity, prioritized, backend=backend)
        fill_bulk(buffer, data)
        if prioritized:
            spread_priorities(buffer)
        errors = td_errors(samples)

        def trial(_: int) -> Measurement:
            def body() -> None:
                for i in range(samples):
                    batch = buffer.sample(BATCH_SIZE, i)
                    if prioritized:
                        buffer.update_priorities(batch.indices, errors[i])

            return Measurement({"batches_per_s": _rate(samples, body)})

        return trial

    return setup


def ours_partitioned_sample(
    capacity: int, data: Transitions, samples: int, parts: int
) -> Callable[[], Trial]:
    """PartitionedReplay.sample(64) with `parts` memories (main included), all of them filled."""

    def setup() -> Trial:
        memory = make_partitioned(capacity, parts)
        fill(memory, data, keys=parts)

        def trial(_: int) -> Measurement:
            def body() -> None:
                for i in range(samples):
                    memory.sample(BATCH_SIZE, i)

            return Measurement({"batches_per_s": _rate(samples, body)})

        return trial

    return setup
