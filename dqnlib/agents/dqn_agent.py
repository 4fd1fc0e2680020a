"""``DQNAgent``: the convenience that pairs a ``QActor`` and a ``QLearner`` over one network
and a replay to sample from."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.agents.actor import QActor
from dqnlib.agents.learner import LearnResult, QLearner, UpdateStats
from dqnlib.exploration import Exploration
from dqnlib.math.losses import LossFn
from dqnlib.math.targets import TargetRule
from dqnlib.replay import Batch, Replay
from dqnlib.schedules import Schedule
from dqnlib.target_update import TargetUpdater
from dqnlib.update_rule import TensorBatch, UpdateRule

__all__ = ["DQNAgent", "LearnResult", "UpdateStats"]


class DQNAgent:
    """An actor and a learner sharing one Q-network, with the replay ``update()`` samples.

    ``actor`` (``QActor``: ``act``, ``predict``, the exploration) acts; ``learner``
    (``QLearner``: optimizer, target network, rule, ``learn(batch)``) learns; the agent's
    methods are theirs. ``q_network`` may be any ``nn.Module``; its output shape is the rule's
    business (the TD rule expects ``[batch, n_actions]``; acting takes the argmax). The update
    rule defaults to ``TDRule(target_rule, loss_fn)`` (Double DQN with the Huber loss).
    ``replay`` is only needed by ``update()`` (sample + learn + priorities); ``learn(batch)``
    takes batches from anywhere. An agent that only acts is a ``QActor``.

    Args:
        q_network: The online Q-network (any ``nn.Module``), moved to ``device``; its target network
            is a deep copy.
        n_actions: The number of actions (a Discrete space), or one count per dimension
            (MultiDiscrete).
        replay: Where ``update()`` samples from; None for an agent given its batches
            (``learn(batch)``).
        optimizer: The optimizer of ``q_network``'s parameters; None: Adam with lr 1e-3 (see
            ``QLearner``).
        update_rule: The learning math; None: ``TDRule(target_rule, loss_fn)``.
        target_rule: The TD target of the default rule; None: ``DoubleDQNTarget()``. Not with
            ``update_rule``.
        loss_fn: The TD loss of the default rule; None: ``huber_loss``. Not with ``update_rule``.
        target_updater: When and how the target network follows the online one; None:
            ``HardUpdate(500)``.
        exploration: How ``act`` picks actions from the Q-values (e.g. ``EpsilonGreedy``); None:
            greedy.
        batch_size: Rows per batch that ``update()`` samples.
        grad_clip_norm: The global L2 norm gradients are clipped to; None: no clipping.
        device: Where the networks live and learn.
        numpy_acting: Whether acting and ``predict`` may compute small MLPs in numpy (CPU only).

    Raises:
        ValueError: If ``n_actions``, ``batch_size`` or ``grad_clip_norm`` is out of range, if
            ``update_rule`` is given with ``target_rule`` or ``loss_fn``, or if ``optimizer`` holds
            none of ``q_network``'s parameters.
    """

    def __init__(
        self,
        q_network: nn.Module,
        n_actions: int | Sequence[int],
        replay: Replay | None = None,
        *,
        optimizer: torch.optim.Optimizer | None = None,
        update_rule: UpdateRule | None = None,
        target_rule: TargetRule | None = None,
        loss_fn: LossFn | None = None,
        target_updater: TargetUpdater | None = None,
        exploration: Exploration | None = None,
        batch_size: int = 64,
        grad_clip_norm: float | None = None,
        device: str | torch.device = "cpu",
        numpy_acting: bool = True,
    ) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.actor = QActor(
            q_network, n_actions, exploration=exploration, device=device, numpy_acting=numpy_acting
        )
        self.learner = QLearner(
            self.actor.q_network,
            optimizer=optimizer,
            update_rule=update_rule,
            target_rule=target_rule,
            loss_fn=loss_fn,
            target_updater=target_updater,
            grad_clip_norm=grad_clip_norm,
            device=device,
        )
        self.replay = replay
        self.batch_size = batch_size

    # ------------------------------------------------------------ the parts
    @property
    def q_network(self) -> nn.Module:
        """The online network the actor acts with and the learner trains."""
        return self.actor.q_network

    @property
    def target_network(self) -> nn.Module | None:
        """The learner's target network (None for a rule without one)."""
        return self.learner.target_network

    @property
    def optimizer(self) -> torch.optim.Optimizer:
        """The learner's optimizer."""
        return self.learner.optimizer

    @property
    def update_rule(self) -> UpdateRule:
        """The learner's update rule."""
        return self.learner.update_rule

    @property
    def exploration(self) -> Exploration | None:
        """The actor's exploration."""
        return self.actor.exploration

    @exploration.setter
    def exploration(self, value: Exploration | None) -> None:
        self.actor.exploration = value

    @property
    def device(self) -> torch.device:
        """Where the networks live."""
        return self.learner.device

    @property
    def n_actions(self) -> int | tuple[int, ...]:
        """The number of actions, or one count per branch."""
        return self.actor.n_actions

    @property
    def num_updates(self) -> int:
        """Gradient steps taken."""
        return self.learner.num_updates

    @num_updates.setter
    def num_updates(self, value: int) -> None:
        self.learner.num_updates = value

    @property
    def lr_schedule(self) -> Schedule | None:
        """The learner's learning-rate factor by env step (None: the base rate)."""
        return self.learner.lr_schedule

    @lr_schedule.setter
    def lr_schedule(self, value: Schedule | None) -> None:
        self.learner.lr_schedule = value

    @property
    def numpy_acting(self) -> bool:
        """Whether acting may compute the network in numpy (``QActor``)."""
        return self.actor.numpy_acting

    @numpy_acting.setter
    def numpy_acting(self, value: bool) -> None:
        self.actor.numpy_acting = value

    # ---------------------------------------------------------------- acting
    def act(self, obs: Any, step: int, random_env_mask: np.ndarray | None = None) -> np.ndarray:
        """The actor's ``act`` (actions with exploration).

        Args:
            obs: A batch of observations ``[num_envs, ...]``.
            step: The env step.
            random_env_mask: ``[num_envs]`` bool for fully random episodes; None: none.
        """
        return self.actor.act(obs, step, random_env_mask)

    def predict(self, obs: Any, episode_start: np.ndarray | None = None) -> np.ndarray:
        """The actor's ``predict`` (greedy actions, the network in eval mode).

        Args:
            obs: A batch of observations ``[batch, ...]``.
            episode_start: ``[batch]`` bool, the rows whose episode starts (a recurrent
                network's state is reset there); None: none.
        """
        return self.actor.predict(obs, episode_start)

    @property
    def recurrent(self) -> bool:
        """Whether the network carries a state per env (``QActor``)."""
        return self.actor.recurrent

    def reset_state(self, mask: np.ndarray | None = None) -> None:
        """The actor's ``reset_state`` (zero the acting states of ``mask``'s envs).

        Args:
            mask: ``[num_envs]`` bool; None: every env.
        """
        self.actor.reset_state(mask)

    def reset_predict(self, mask: np.ndarray | None = None) -> None:
        """The actor's ``reset_predict`` (zero ``predict``'s states of ``mask``'s rows).

        Args:
            mask: ``[batch]`` bool; None: every row.
        """
        self.actor.reset_predict(mask)

    def recurrent_state(self, num_envs: int) -> np.ndarray | None:
        """The actor's ``recurrent_state`` (the acting states, None for feed-forward).

        Args:
            num_envs: The number of envs acted for.
        """
        return self.actor.recurrent_state(num_envs)

    def epsilon(self, step: int) -> float:
        """The exploration's epsilon at ``step`` (0 without exploration).

        Args:
            step: The env step.
        """
        return self.actor.epsilon(step)

    def random_env_mask(self, episode_indices: np.ndarray) -> np.ndarray | None:
        """Which envs play a fully random episode (None: none).

        Args:
            episode_indices: Each env's 0-based episode index, ``[num_envs]``.
        """
        return self.actor.random_env_mask(episode_indices)

    # -------------------------------------------------------------- learning
    def tensors(self, batch: Batch, weighted: bool = True) -> TensorBatch:
        """The learner's ``tensors`` (a replay batch on its device).

        Args:
            batch: The batch a replay sampled.
            weighted: Whether to keep the importance weights.
        """
        return self.learner.tensors(batch, weighted)

    def learn(self, batch: Batch | TensorBatch, with_stats: bool = False) -> LearnResult:
        """The learner's ``learn``: one gradient step on ``batch``.

        Args:
            batch: A replay batch or a ``TensorBatch`` on ``device``.
            with_stats: Whether to read the loss and the rule's stats on the host.
        """
        return self.learner.learn(batch, with_stats)

    def update(self, step: int = 0, with_stats: bool = False) -> UpdateStats | None:
        """Sample a batch from ``replay``, ``learn`` from it, send the new priorities back
        (when ``replay.uses_priorities``). Returns ``UpdateStats`` when ``with_stats``.

        Args:
            step: The env step, passed to the replay's ``sample`` (a prioritized sampler's beta
                schedule).
            with_stats: Whether to return the step's stats.

        Returns:
            The step's stats when ``with_stats``, else None.

        Raises:
            RuntimeError: If the agent has no replay.
        """
        if self.replay is None:
            raise RuntimeError("update() samples from a replay: give one, or call learn(batch)")
        batch = self.replay.sample(self.batch_size, step)
        prioritized = self.replay.uses_priorities
        result = self.learner.learn(self.learner.tensors(batch, weighted=prioritized), with_stats)
        if prioritized and result.priorities is not None:
            self.replay.update_priorities(batch.indices, result.priorities.cpu().numpy())
        return result.stats

    def priorities(self, batch: Batch) -> np.ndarray:
        """The learner's ``priorities`` of ``batch`` (no learning).

        Args:
            batch: The rows to score.
        """
        return self.learner.priorities(batch)

    # ------------------------------------------------------- steering (guard)
    @property
    def learning_rate(self) -> float:
        """The learner's current learning rate."""
        return self.learner.learning_rate

    @property
    def base_learning_rate(self) -> float:
        """The rate ``lr_schedule`` scales."""
        return self.learner.base_learning_rate

    def set_learning_rate(self, rate: float) -> None:
        """Set the learner's base learning rate.

        Args:
            rate: The new base learning rate.
        """
        self.learner.set_learning_rate(rate)

    def schedule_learning_rate(self, step: int) -> None:
        """Follow the learner's ``lr_schedule`` to env step ``step``.

        Args:
            step: The env step.
        """
        self.learner.schedule_learning_rate(step)

    def snapshot(self) -> dict[str, Any]:
        """The learner's ``snapshot`` (a deep copy of networks, optimizer, update count)."""
        return self.learner.snapshot()

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """Go back to a ``snapshot()``.

        Args:
            snapshot: What ``snapshot()`` returned.
        """
        self.learner.restore(snapshot)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimizer, counters, exploration, torch's random state and a recurrent
        network's acting states (the replay is saved by its owner: ``Trainer.state_dict``)."""
        learner = self.learner.state_dict()
        base_lr, lr_step = learner.pop("base_lr"), learner.pop("lr_step")
        exploration = self.exploration
        return {
            **learner,
            "exploration": exploration.state_dict() if exploration is not None else None,
            "torch_rng": torch.get_rng_state(),
            "base_lr": base_lr,
            "lr_step": lr_step,
            "hidden": self.actor.state_dict()["hidden"],
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.learner.load_state_dict(state)
        if self.exploration is not None and state.get("exploration") is not None:
            self.exploration.load_state_dict(state["exploration"])
        torch.set_rng_state(state["torch_rng"])
        self.actor.load_hidden(state.get("hidden"))
