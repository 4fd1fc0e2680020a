"""PQN's loop shape (Gallici et al. 2024): a rollout of every env, Q(lambda) returns, then
epochs of minibatch updates over it; no replay memory and no target network.

``RolloutBuffer`` is the sink the collector fills (the last ``length`` steps of each env, in
order); ``RolloutSchedule`` is the trainer's update schedule for it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from dqnlib._moved import moved_name
from dqnlib.agents import DQNAgent, UpdateStats
from dqnlib.config import TrainConfig
from dqnlib.math.actions import masked
from dqnlib.math.returns import q_lambda_returns
from dqnlib.replay import Batch, Replay
from dqnlib.rules.lambda_return import RETURNS
from dqnlib.spaces import MASK_KEY, Observation, as_tensors, observation_layout
from dqnlib.update_rule import TensorBatch

_FIELDS = ("obs", "action", "reward", "discount", "next_obs", "episode_start")


class RolloutBuffer:
    """The latest ``length`` transitions of each of ``num_envs`` envs, kept in time order.

    ``ready`` once every env holds ``length``; an env that runs ahead (others lost a
    transition to ``train.nonfinite='drop'``) keeps up to ``length`` more, which move to the
    front at ``clear()``. When nobody consumes the rollouts (learning frozen), an env whose
    ``2 * length`` slots are full drops its oldest ``length``. Implements the ``Replay``
    protocol so the trainer can fill, checkpoint and report it; ``sample`` draws uniformly
    from what it holds.

    Args:
        length: Steps per env in a rollout (an int >= 1).
        num_envs: The number of envs.
        observation_shape: The stored shape of one observation.
        observation_dtype: The stored observation dtype.
        action_shape: The shape of one action; default ``()``.
        action_dtype: The actions' dtype; default int64.
        seed: Seeds ``sample``'s generator; None: fresh entropy.

    Raises:
        ValueError: If ``length`` is not an int >= 1.
    """

    uses_priorities = False

    def __init__(
        self,
        length: int,
        num_envs: int,
        observation_shape: tuple[int, ...],
        observation_dtype: Any,
        action_shape: tuple[int, ...] = (),
        action_dtype: Any = np.int64,
        seed: int | None = 0,
    ) -> None:
        if isinstance(length, bool) or not isinstance(length, int) or length < 1:
            raise ValueError(f"length must be an int >= 1, got {length!r}")
        self.length, self.num_envs = length, num_envs
        rows = 2 * length
        shape = (rows, num_envs)
        self.arrays = {
            "obs": np.zeros((*shape, *observation_shape), dtype=observation_dtype),
            "action": np.zeros((*shape, *action_shape), dtype=action_dtype),
            "reward": np.zeros(shape, dtype=np.float32),
            "discount": np.zeros(shape, dtype=np.float32),
            "next_obs": np.zeros((*shape, *observation_shape), dtype=observation_dtype),
            "episode_start": np.zeros(shape, dtype=bool),
        }
        self.filled = np.zeros(num_envs, dtype=np.int64)
        self.rng = np.random.default_rng(seed)

    def extend(self, transitions: Mapping[str, np.ndarray]) -> None:
        """Append completed one-step transitions (each row to its env's next slot).

        Args:
            transitions: One-step transitions with ``env_id``, at most one per env.

        Raises:
            ValueError: If an env appears twice (n_step > 1).
        """
        envs = np.asarray(transitions["env_id"])
        if len(np.unique(envs)) != len(envs):
            raise ValueError("a rollout takes one transition per env per step (n_step must be 1)")
        full = envs[self.filled[envs] >= len(self.arrays["reward"])]
        if len(full):  # nobody consumed (learning frozen): those envs drop their oldest steps
            for value in self.arrays.values():
                value[: self.length, full] = value[self.length :, full]
            self.filled[full] -= self.length
        slots = self.filled[envs]
        for name in _FIELDS:
            self.arrays[name][slots, envs] = transitions[name]
        self.filled[envs] += 1

    @property
    def ready(self) -> bool:
        """Every env holds a full rollout of ``length`` steps."""
        return bool((self.filled >= self.length).all())

    def rollout(self) -> dict[str, np.ndarray]:
        """A copy of the first ``length`` steps of every env, time first (``[T, N, ...]``), with
        ``continues``: 1 where the env's episode goes on into the next step of the rollout."""
        out = {name: value[: self.length].copy() for name, value in self.arrays.items()}
        following_start = self.arrays["episode_start"][1 : self.length + 1].copy()
        following_start[-1] = True  # the rollout's last step bootstraps
        out["continues"] = (~following_start).astype(np.float32)
        return out

    def clear(self) -> None:
        """Drop the consumed rollout; steps an env ran ahead move to the front."""
        extra = self.filled - self.length
        for value in self.arrays.values():
            value[: self.length] = value[self.length :]
        self.filled = np.maximum(extra, 0)

    def __len__(self) -> int:
        return int(np.minimum(self.filled, self.length).sum())

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """``batch_size`` stored transitions drawn uniformly (with replacement).

        Args:
            batch_size: Rows to draw.
            step: Ignored.

        Returns:
            The batch (weights ones; indices ``t * num_envs + env``).

        Raises:
            ValueError: If the buffer is empty.
        """
        held = np.flatnonzero(np.arange(len(self.arrays["reward"]))[:, None] < self.filled)
        if not len(held):
            raise ValueError("the rollout buffer is empty")
        t, e = np.divmod(held[self.rng.integers(len(held), size=batch_size)], self.num_envs)
        a = self.arrays
        weights = np.ones(batch_size, np.float32)
        return Batch(
            a["obs"][t, e],
            a["action"][t, e],
            a["reward"][t, e],
            a["discount"][t, e],
            a["next_obs"][t, e],
            weights,
            t * self.num_envs + e,
        )

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Nothing: a rollout is not prioritised.

        Args:
            indices: Ignored.
            td_errors: Ignored.
        """

    def fill_levels(self) -> dict[str, int]:
        """Transitions held, as ``{"rollout": n}``."""
        return {"rollout": len(self)}

    def state_dict(self) -> dict[str, Any]:
        """The arrays, fill counts and generator state."""
        return {
            "arrays": {k: v.copy() for k, v in self.arrays.items()},
            "filled": self.filled.copy(),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` returned.

        Args:
            state: What ``state_dict()`` returned.

        Raises:
            ValueError: If an array's shape differs (another rollout length or env count).
        """
        for name, value in state["arrays"].items():
            if value.shape != self.arrays[name].shape:
                raise ValueError(
                    f"rollout buffer {name} has shape {value.shape} in the checkpoint but "
                    f"{self.arrays[name].shape} here (a different rollout length or env count)"
                )
            self.arrays[name][...] = value
        self.filled = np.asarray(state["filled"], dtype=np.int64).copy()
        self.rng.bit_generator.state = state["rng"]


class RolloutSchedule:
    """PQN: when every env has run ``length`` steps, compute the Q(lambda) returns of the
    rollout with the current network (``lam``), then ``epochs`` passes of ``minibatches``
    shuffled minibatches through ``agent.learn`` (the rule regresses onto the returns:
    ``LambdaReturnRule``), then start the next rollout.

    Gradient steps per rollout: ``epochs * minibatches``; each minibatch holds
    ``length * num_envs / minibatches`` rows. Shuffles draw from torch's generator (saved in
    the agent's checkpoints). Updates are logged every ``train.log_every_updates``;
    ``train.learning_starts``, ``train_every`` and ``gradient_steps`` play no part. The buffer
    holds all there is to checkpoint.

    Args:
        settings: The ``train`` section (``log_every_updates``); None: its defaults.
        length: Steps per env in a rollout (an int >= 1).
        epochs: Passes over each rollout (an int >= 1).
        minibatches: Minibatches per pass (an int >= 1).
        lam: lambda of the Q(lambda) returns, in [0, 1].

    Raises:
        ValueError: If a value is out of range.
    """

    def __init__(
        self,
        settings: TrainConfig | None = None,
        length: int = 32,
        epochs: int = 2,
        minibatches: int = 4,
        lam: float = 0.65,
    ) -> None:
        for name, value in (("length", length), ("epochs", epochs), ("minibatches", minibatches)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if not 0.0 <= lam <= 1.0:
            raise ValueError(f"lam must be in [0, 1], got {lam!r}")
        self.length, self.epochs, self.minibatches, self.lam = length, epochs, minibatches, lam
        self.log_every = (TrainConfig() if settings is None else settings).log_every_updates

    def replay_for(
        self, observation_space: gym.Space, action_space: gym.Space, num_envs: int, seed: int
    ) -> RolloutBuffer:
        """The ``RolloutBuffer`` the collector fills.

        Args:
            observation_space: The env's single observation space.
            action_space: The env's single action space.
            num_envs: The number of parallel envs.
            seed: Seeds the buffer's ``sample``.

        Returns:
            An empty buffer of ``length`` steps per env.

        Raises:
            ValueError: If a rollout has fewer rows than ``minibatches``.
        """
        if self.length * num_envs < self.minibatches:
            raise ValueError(
                f"a rollout of {self.length} steps x {num_envs} envs cannot fill "
                f"{self.minibatches} minibatches"
            )
        layout = observation_layout(observation_space)
        return RolloutBuffer(
            self.length,
            num_envs,
            layout.shape,
            layout.dtype,
            tuple(action_space.shape),
            action_space.dtype,
            seed=seed,
        )

    def returns(self, network: torch.nn.Module, data: dict[str, torch.Tensor]) -> torch.Tensor:
        """Q(lambda) returns ``[T, N]`` of a rollout (tensors ``[T, N, ...]``; ``next_obs`` may
        be a dict of them, whose ``action_mask`` entry limits the bootstrap), no gradient.

        Args:
            network: The online Q-network (bootstraps each step from max_a Q(s', a)).
            data: The rollout's tensors by name (reward, discount, next_obs, continues;
                next_action_mask optional).
        """
        with torch.no_grad():
            steps, envs = data["reward"].shape
            next_obs = _map(data["next_obs"], lambda x: x.flatten(0, 1))
            mask = data.get("next_action_mask")
            if isinstance(next_obs, dict) and MASK_KEY in next_obs:
                mask = next_obs[MASK_KEY].bool()
            q_next = masked(network(next_obs), mask)
            next_value = q_next.amax(1).view(steps, envs)
            return q_lambda_returns(
                data["reward"], data["discount"], next_value, data["continues"], self.lam
            )

    def learn(self, step: int, agent: DQNAgent, replay: Replay) -> list[UpdateStats]:
        """When the rollout is full: its returns, ``epochs`` passes of minibatch updates, then
        a new rollout.

        Args:
            step: The env steps collected so far (a rollout is due when it is full, not by step).
            agent: The agent that learns.
            replay: The ``RolloutBuffer`` the collector fills.

        Returns:
            The stats of the logged updates.

        Raises:
            TypeError: If ``replay`` is not a ``RolloutBuffer``.
        """
        if not isinstance(replay, RolloutBuffer):
            raise TypeError("RolloutSchedule needs the trainer's replay to be its RolloutBuffer")
        if not replay.ready:
            return []
        device = agent.device
        data = {k: as_tensors(v, device) for k, v in replay.rollout().items()}
        agent.q_network.train()
        returns = self.returns(agent.q_network, data).flatten()
        flat = {
            k: _map(data[k], lambda x: x.flatten(0, 1))
            for k in ("obs", "action", "reward", "discount", "next_obs")
        }
        rows, logged = len(returns), []
        for _ in range(self.epochs):
            order = torch.randperm(rows, device=device)
            for part in order.tensor_split(self.minibatches):
                rows_of = {k: _map(v, lambda x, p=part: x[p]) for k, v in flat.items()}
                batch = TensorBatch(
                    rows_of["obs"],
                    rows_of["action"],
                    rows_of["reward"],
                    rows_of["discount"],
                    rows_of["next_obs"],
                    extras={RETURNS: returns[part]},
                )
                log_now = (agent.num_updates + 1) % self.log_every == 0
                stats = agent.learn(batch, with_stats=log_now).stats
                if stats is not None:
                    logged.append(stats)
        replay.clear()
        return logged

    def state_dict(self) -> dict[str, Any]:
        """Nothing: the rollout buffer holds what a checkpoint needs."""
        return {}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Nothing to restore (see ``state_dict``).

        Args:
            state: What ``state_dict()`` returned.
        """

    def __repr__(self) -> str:
        return (
            f"RolloutSchedule(length={self.length}, epochs={self.epochs}, "
            f"minibatches={self.minibatches}, lam={self.lam})"
        )


def _map(value: Observation, fn: Callable[[torch.Tensor], torch.Tensor]) -> Observation:
    """``fn`` on a tensor, or on each tensor of a dict of them (Dict observations)."""
    return {k: fn(v) for k, v in value.items()} if isinstance(value, dict) else fn(value)


def __getattr__(name: str) -> Any:
    """Names of 0.2 (``RolloutLearner``), from where they live now."""
    return moved_name(__name__, name)
