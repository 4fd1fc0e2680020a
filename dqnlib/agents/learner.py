"""The learning half of an agent: optimizer, target network, update rule and target updater
around the online Q-network; ``learn(batch)`` is one gradient step."""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.math.losses import LossFn
from dqnlib.math.targets import TargetRule
from dqnlib.networks.noisy import noisy_layers
from dqnlib.replay import Batch
from dqnlib.rules.td import TDRule
from dqnlib.schedules import Schedule
from dqnlib.spaces import MASK_KEY, as_tensors, to_tensor
from dqnlib.target_update import HardUpdate, TargetUpdater
from dqnlib.update_rule import TensorBatch, UpdateRule


def clip_grad_norm(parameters: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale the gradients in place so that their global L2 norm is at most ``max_norm``.

    The same rule as ``torch.nn.utils.clip_grad_norm_`` (coefficient max_norm / (norm + 1e-6),
    capped at 1) in a few foreach ops without its per-device grouping (cheaper on a small
    network). On the CPU, where reading the coefficient costs no device sync, gradients
    already within the bound are left untouched (scaling them by the capped coefficient 1.0
    would not change them). Returns the norm before clipping.

    Args:
        parameters: The tensors whose ``.grad`` to clip (those without a gradient are skipped).
        max_norm: The largest global L2 norm allowed.

    Returns:
        The global L2 norm of the gradients before clipping (a 0-dim tensor; zero without
            gradients).
    """
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return torch.zeros(())
    norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads)))
    coefficient = max_norm / (norm + 1e-6)
    if norm.device.type == "cpu" and coefficient.item() >= 1.0:
        return norm
    torch._foreach_mul_(grads, coefficient.clamp_(max=1.0))
    return norm


@dataclass(frozen=True)
class UpdateStats:
    """What one logged gradient step measured: the loss, the learning rate and the rule's
    own stats (``values``; the TD rule gives q_mean_abs, q_max_abs, td_error_mean_abs), each
    also readable as an attribute.

    Args:
        loss: The step's loss.
        learning_rate: The optimizer's learning rate at the step.
        values: The rule's own stats by name (the TD rule: q_mean_abs, q_max_abs,
            td_error_mean_abs).
        update: The learner's update count after the step (the step's number, from 1).
    """

    loss: float
    learning_rate: float
    values: Mapping[str, float]
    update: int = 0

    def __getattr__(self, name: str) -> float:
        try:
            return self.values[name]
        except KeyError:
            raise AttributeError(f"UpdateStats has no {name!r}") from None

    def row(self) -> dict[str, float]:
        """One flat row for updates.csv."""
        return {"loss": self.loss, **self.values, "learning_rate": self.learning_rate}


@dataclass(frozen=True)
class LearnResult:
    """``learn``'s output: per-row priorities (absolute value = new priority) and stats.

    Args:
        priorities: Per-row tensor ``[batch]`` whose absolute value is each row's new priority, or
            None when the rule gives none.
        stats: The step's stats, or None unless asked for (``with_stats``).
    """

    priorities: torch.Tensor | None
    stats: UpdateStats | None


class QLearner:
    """The learning half of an agent: the online network's optimizer, its target network,
    the update rule and the target updater; ``learn(batch)`` is one gradient step.

    ``online`` is the network the actor acts with (shared, not copied); the target network is
    a deep copy (when the rule ``uses_target``). Noisy layers get a new sample before every
    update, the target network's independently of the online's.

    Args:
        online: The online Q-network (any ``nn.Module``), moved to ``device``.
        optimizer: The optimizer of ``online``'s parameters; None: Adam with lr 1e-3 and torch's
            default eps (1e-8), fused on CPU and CUDA (``build_agent`` passes one with the config's
            ``agent.lr``/``agent.adam_eps``).
        update_rule: The learning math; None: ``TDRule(target_rule, loss_fn)``.
        target_rule: The TD target of the default rule; None: ``DoubleDQNTarget()``. Not with
            ``update_rule``.
        loss_fn: The TD loss of the default rule; None: ``huber_loss``. Not with ``update_rule``.
        target_updater: When and how the target network follows the online one, called after each
            update; None: ``HardUpdate(500)`` (a copy every 500 updates).
        grad_clip_norm: The global L2 norm gradients are clipped to; None: no clipping.
        device: Where the networks live and learn.

    Raises:
        ValueError: If ``grad_clip_norm`` is out of range, if ``update_rule`` is given with
            ``target_rule`` or ``loss_fn``, or if ``optimizer`` holds none of ``online``'s
            parameters.
    """

    def __init__(
        self,
        online: nn.Module,
        *,
        optimizer: torch.optim.Optimizer | None = None,
        update_rule: UpdateRule | None = None,
        target_rule: TargetRule | None = None,
        loss_fn: LossFn | None = None,
        target_updater: TargetUpdater | None = None,
        grad_clip_norm: float | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        if grad_clip_norm is not None and not grad_clip_norm > 0:
            raise ValueError(f"grad_clip_norm must be > 0 or None, got {grad_clip_norm}")
        if update_rule is not None and (target_rule is not None or loss_fn is not None):
            raise ValueError("give update_rule, or target_rule/loss_fn for a TDRule, not both")
        self.device = torch.device(device)
        self.q_network = online.to(self.device)
        self.grad_clip_norm = grad_clip_norm
        self.num_updates = 0
        self.lr_schedule: Schedule | None = None
        """A factor of the base learning rate by env step (``schedule_learning_rate``); None:
        the base rate throughout."""
        self._lr_step = 0
        kwargs = {} if loss_fn is None else {"loss": loss_fn}
        self.update_rule: UpdateRule = update_rule or TDRule(target_rule, **kwargs)
        self.target_network: nn.Module | None = None
        self._noisy = noisy_layers(self.q_network)
        self._noisy_target: list[nn.Module] = []
        if self.update_rule.uses_target:
            self.target_network = copy.deepcopy(self.q_network).requires_grad_(False).train()
            self._noisy_target = noisy_layers(self.target_network)
        self.optimizer = optimizer or torch.optim.Adam(
            self.q_network.parameters(), lr=1e-3, fused=self.device.type in ("cpu", "cuda") or None
        )
        self.target_updater = target_updater or HardUpdate(500)
        self._trained_parameters = [p for p in self.q_network.parameters() if p.requires_grad]
        _check_optimizer(self.optimizer, self._trained_parameters)
        self._base_lr = float(self.optimizer.param_groups[0]["lr"])

    def tensors(self, batch: Batch, weighted: bool = True) -> TensorBatch:
        """A replay ``Batch`` on the learner's device (see ``tensor_batch``).

        Args:
            batch: The batch a replay sampled.
            weighted: Whether to keep the importance weights.
        """
        return tensor_batch(batch, self.device, weighted)

    def learn(self, batch: Batch | TensorBatch, with_stats: bool = False) -> LearnResult:
        """One gradient step on ``batch``: the rule's loss, the optimizer step (with gradient
        clipping), the target update. Stats are read on the host only ``with_stats``.

        Args:
            batch: A replay batch (converted with ``tensors``) or a ``TensorBatch`` already on
                ``device``.
            with_stats: Whether to read the loss and the rule's stats on the host (one sync).

        Returns:
            The rule's priorities, and the stats when ``with_stats``.
        """
        if isinstance(batch, Batch):
            batch = self.tensors(batch)
        if not self.q_network.training:
            self.q_network.train()
        if self._noisy or self._noisy_target:
            _resample(self._noisy)
            _resample(self._noisy_target)
        output = self.update_rule(self.q_network, self.target_network, batch, with_stats)
        _zero_grad(self.optimizer)
        output.loss.backward()
        if self.grad_clip_norm is not None:
            clip_grad_norm(self._trained_parameters, self.grad_clip_norm)
        self.optimizer.step()
        self.num_updates += 1
        if self.target_network is not None:
            self.target_updater(self.num_updates, self.target_network, self.q_network)
        if not with_stats:
            return LearnResult(output.priorities, None)
        names = list(output.stats)
        values = torch.stack([output.loss.detach(), *output.stats.values()]).tolist()
        rule_stats = dict(zip(names, values[1:], strict=True))
        stats = UpdateStats(values[0], self.learning_rate, rule_stats, self.num_updates)
        return LearnResult(output.priorities, stats)

    def priorities(self, batch: Batch) -> np.ndarray:
        """Priorities of ``batch``'s rows without learning (an actor's own transitions).

        Args:
            batch: The rows to score (importance weights ignored).

        Returns:
            ``[batch]`` float array of non-negative priorities (the TD rule: |TD error|).
        """
        tensors = self.tensors(batch, weighted=False)
        priorities = self.update_rule.priorities(self.q_network, self.target_network, tensors)
        return priorities.abs().cpu().numpy()

    # ------------------------------------------------------- steering (guard)
    @property
    def learning_rate(self) -> float:
        """The first parameter group's learning rate (the base rate times the schedule's
        factor at the last scheduled step)."""
        return float(self.optimizer.param_groups[0]["lr"])

    @property
    def base_learning_rate(self) -> float:
        """The rate ``lr_schedule`` scales (what ``set_learning_rate`` set)."""
        return self._base_lr

    def set_learning_rate(self, rate: float) -> None:
        """Set the base learning rate: every parameter group gets it times the schedule's
        factor at the last scheduled step (the rate itself without a schedule).

        Args:
            rate: The new base learning rate.
        """
        self._base_lr = float(rate)
        self._apply_learning_rate()

    def schedule_learning_rate(self, step: int) -> None:
        """Follow ``lr_schedule`` to env step ``step`` (the trainer calls it before learning);
        nothing without a schedule.

        Args:
            step: The env step.
        """
        if self.lr_schedule is not None:
            self._lr_step = int(step)
            self._apply_learning_rate()

    def _apply_learning_rate(self) -> None:
        factor = 1.0 if self.lr_schedule is None else self.lr_schedule(self._lr_step)
        for group in self.optimizer.param_groups:
            group["lr"] = self._base_lr * factor

    def snapshot(self) -> dict[str, Any]:
        """A deep copy of what learning changes (networks, optimizer, update count)."""
        return copy.deepcopy(self.learning_state())

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """Go back to a ``snapshot()``.

        Args:
            snapshot: What ``snapshot()`` returned (its ``num_updates`` is not restored).
        """
        self.q_network.load_state_dict(snapshot["q_network"])
        if self.target_network is not None:
            self.target_network.load_state_dict(snapshot["target_network"])
        self.optimizer.load_state_dict(snapshot["optimizer"])

    def learning_state(self) -> dict[str, Any]:
        """The networks, the optimizer and the update count, as they are (not copied)."""
        return {
            "q_network": self.q_network.state_dict(),
            "target_network": (
                None if self.target_network is None else self.target_network.state_dict()
            ),
            "optimizer": self.optimizer.state_dict(),
            "num_updates": self.num_updates,
        }

    def state_dict(self) -> dict[str, Any]:
        """``learning_state`` and the learning-rate schedule's position."""
        return {**self.learning_state(), "base_lr": self._base_lr, "lr_step": self._lr_step}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` saved (a checkpoint from before the schedule: its lr).

        Args:
            state: What ``state_dict()`` returned.
        """
        self.restore(state)
        self.num_updates = int(state["num_updates"])
        self._base_lr = float(state.get("base_lr", self.learning_rate))
        self._lr_step = int(state.get("lr_step", 0))


def tensor_batch(batch: Batch, device: torch.device, weighted: bool = True) -> TensorBatch:
    """A replay ``Batch`` as tensors on ``device`` (weights dropped unless ``weighted``).

    Args:
        batch: The batch a replay sampled.
        device: Where the tensors go.
        weighted: Whether to keep the importance weights (False: ``weights`` is None, every row
            weighs the same).

    Returns:
        The batch's arrays as tensors on ``device`` (an ``action_mask`` observation entry
            becomes ``action_mask``/``next_action_mask``).
    """
    obs = as_tensors(batch.obs, device)
    next_obs = obs if batch.next_obs is batch.obs else as_tensors(batch.next_obs, device)
    action_mask = _optional(batch.action_mask, device)
    next_action_mask = _optional(batch.next_action_mask, device)
    if isinstance(obs, dict) and MASK_KEY in obs:  # the mask is an observation entry
        action_mask, next_action_mask = obs[MASK_KEY].bool(), next_obs[MASK_KEY].bool()
    return TensorBatch(
        obs,
        to_tensor(batch.action, device),
        to_tensor(batch.reward, device),
        to_tensor(batch.discount, device),
        next_obs,
        to_tensor(batch.weights, device) if weighted else None,
        batch.indices,
        batch.partition,
        action_mask,
        next_action_mask,
        {name: to_tensor(value, device) for name, value in batch.extras.items()},
        _optional(batch.mask, device),
        _optional(batch.state, device),
    )


def _zero_grad(optimizer: torch.optim.Optimizer) -> None:
    """``optimizer.zero_grad(set_to_none=True)``: what torch's does (every optimized
    parameter's grad set to None) without its profiler scope and foreach bookkeeping; an
    optimizer class with a ``zero_grad`` of its own gets its own call."""
    if type(optimizer).zero_grad is not torch.optim.Optimizer.zero_grad:
        optimizer.zero_grad(set_to_none=True)
        return
    for group in optimizer.param_groups:
        for parameter in group["params"]:
            parameter.grad = None


def _resample(layers: list[nn.Module]) -> None:
    for layer in layers:
        layer.resample_noise()


def _optional(value: np.ndarray | None, device: torch.device) -> torch.Tensor | None:
    return None if value is None else to_tensor(value, device)


def _check_optimizer(optimizer: torch.optim.Optimizer, trained: list[torch.Tensor]) -> None:
    """The optimizer must step the network's own parameters (not those of one it replaced)."""
    stepped = {id(p) for group in optimizer.param_groups for p in group["params"]}
    if trained and not any(id(p) in stepped for p in trained):
        raise ValueError(
            "the optimizer does not hold any parameter of q_network: build the optimizer "
            "after the network (build_trainer(config, network=...) does)"
        )
