"""Peer replay runners: Stable-Baselines3, Tianshou and TorchRL buffers on the same transitions.

Per-step inputs are built before the timer starts (in each library's own container type), so
the timed loop measures the buffer, not the conversion; that is generous to the peers.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from benchmarks.harness import Measurement, Trial, require
from benchmarks.harness import timed_rate as _rate
from benchmarks.replay_data import BATCH_SIZE, OBS_DIM, Transitions, td_errors

# --- Stable-Baselines3 -------------------------------------------------------------------------


def _sb3_buffer(capacity: int):
    require("stable_baselines3")
    import gymnasium as gym
    from stable_baselines3.common.buffers import ReplayBuffer

    obs_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    return ReplayBuffer(capacity, obs_space, gym.spaces.Discrete(2), device="cpu", n_envs=1)


def _sb3_steps(data: Transitions) -> list[tuple]:
    done = data.terminated.astype(np.float32)
    return [
        (data.obs[i : i + 1], data.next_obs[i : i + 1], data.action[i : i + 1, None],
         data.reward[i : i + 1], done[i : i + 1], [{}])
        for i in range(len(data))
    ]  # fmt: skip


def sb3_add(capacity: int, data: Transitions) -> Callable[[], Trial]:
    """SB3 ReplayBuffer.add, one transition per call."""

    def setup() -> Trial:
        _sb3_buffer(16)
        steps = _sb3_steps(data)

        def trial(_: int) -> Measurement:
            buffer = _sb3_buffer(capacity)

            def body() -> None:
                for step in steps:
                    buffer.add(*step)

            return Measurement({"adds_per_s": _rate(len(steps), body)})

        return trial

    return setup


def sb3_sample(capacity: int, data: Transitions, samples: int) -> Callable[[], Trial]:
    """SB3 ReplayBuffer.sample(64) from a full buffer (returns torch tensors)."""

    def setup() -> Trial:
        buffer = _sb3_buffer(capacity)
        for step in _sb3_steps(data):
            buffer.add(*step)

        def trial(_: int) -> Measurement:
            def body() -> None:
                for _ in range(samples):
                    buffer.sample(BATCH_SIZE)

            return Measurement({"batches_per_s": _rate(samples, body)})

        return trial

    return setup


# --- Tianshou ----------------------------------------------------------------------------------


def _tianshou_steps(data: Transitions) -> list:
    require("tianshou")
    from tianshou.data import Batch

    return [
        Batch(obs=data.obs[i], act=data.action[i], rew=data.reward[i],
              terminated=data.terminated[i], truncated=data.truncated[i],
              obs_next=data.next_obs[i], info={})
        for i in range(len(data))
    ]  # fmt: skip


def _tianshou_buffer(capacity: int, prioritized: bool):
    require("tianshou")
    from tianshou.data import PrioritizedReplayBuffer, ReplayBuffer

    if prioritized:
        return PrioritizedReplayBuffer(capacity, alpha=0.6, beta=0.4)
    return ReplayBuffer(capacity)


def tianshou_add(capacity: int, data: Transitions) -> Callable[[], Trial]:
    """Tianshou ReplayBuffer.add, one transition (a Batch) per call."""

    def setup() -> Trial:
        steps = _tianshou_steps(data)

        def trial(_: int) -> Measurement:
            buffer = _tianshou_buffer(capacity, prioritized=False)

            def body() -> None:
                for step in steps:
                    buffer.add(step)

            return Measurement({"adds_per_s": _rate(len(steps), body)})

        return trial

    return setup


def tianshou_sample(
    capacity: int, data: Transitions, samples: int, prioritized: bool
) -> Callable[[], Trial]:
    """Tianshou sample(64); prioritized also calls update_weight(indices, |td|)."""

    def setup() -> Trial:
        buffer = _tianshou_buffer(capacity, prioritized)
        for step in _tianshou_steps(data):
            buffer.add(step)
        errors = td_errors(samples)

        def trial(_: int) -> Measurement:
            def body() -> None:
                for i in range(samples):
                    _, indices = buffer.sample(BATCH_SIZE)
                    if prioritized:
                        buffer.update_weight(indices, errors[i])

            return Measurement({"batches_per_s": _rate(samples, body)})

        return trial

    return setup


# --- TorchRL -----------------------------------------------------------------------------------


def _torchrl_batch(data: Transitions):
    require("torchrl")
    import torch
    from tensordict import TensorDict

    return TensorDict(
        {
            "observation": torch.from_numpy(data.obs),
            "action": torch.from_numpy(data.action),
            "reward": torch.from_numpy(data.reward),
            "next_observation": torch.from_numpy(data.next_obs),
            "terminated": torch.from_numpy(data.terminated),
            "truncated": torch.from_numpy(data.truncated),
        },
        batch_size=[len(data)],
    )


def _torchrl_buffer(capacity: int, prioritized: bool):
    require("torchrl")
    from torchrl.data import LazyTensorStorage, PrioritizedReplayBuffer, ReplayBuffer

    storage = LazyTensorStorage(capacity)
    if prioritized:
        return PrioritizedReplayBuffer(alpha=0.6, beta=0.4, storage=storage, batch_size=BATCH_SIZE)
    return ReplayBuffer(storage=storage, batch_size=BATCH_SIZE)


def torchrl_add(capacity: int, data: Transitions) -> Callable[[], Trial]:
    """TorchRL ReplayBuffer(LazyTensorStorage).add, one TensorDict transition per call."""

    def setup() -> Trial:
        batch = _torchrl_batch(data)
        steps = [batch[i] for i in range(len(data))]

        def trial(_: int) -> Measurement:
            buffer = _torchrl_buffer(capacity, prioritized=False)

            def body() -> None:
                for step in steps:
                    buffer.add(step)

            return Measurement({"adds_per_s": _rate(len(steps), body)})

        return trial

    return setup


def torchrl_sample(
    capacity: int, data: Transitions, samples: int, prioritized: bool
) -> Callable[[], Trial]:
    """TorchRL sample(64); prioritized also calls update_priority(index, |td|)."""

    def setup() -> Trial:
        import torch

        buffer = _torchrl_buffer(capacity, prioritized)
        buffer.extend(_torchrl_batch(data))
        errors = torch.from_numpy(td_errors(samples))

        def trial(_: int) -> Measurement:
            def body() -> None:
                for i in range(samples):
                    if prioritized:
                        _, info = buffer.sample(return_info=True)
                        buffer.update_priority(info["index"], errors[i])
                    else:
                        buffer.sample()

            return Measurement({"batches_per_s": _rate(samples, body)})

        return trial

    return setup
