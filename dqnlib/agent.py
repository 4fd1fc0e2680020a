"""The DQN-family agent: acts with a Q-network and learns from batches through an update rule."""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.exploration import Exploration, QValues, masked_greedy
from dqnlib.math.losses import LossFn
from dqnlib.math.targets import TargetRule
from dqnlib.networks.noisy import noisy_layers
from dqnlib.networks.numpy_forward import ActingForward
from dqnlib.replay import Batch, Replay
from dqnlib.rules.td import TDRule
from dqnlib.schedules import Schedule
from dqnlib.spaces import MASK_KEY, as_tensors, mask_of, to_tensor
from dqnlib.target_update import HardUpdate, TargetUpdater
from dqnlib.update_rule import TensorBatch, UpdateRule


def clip_grad_norm(parameters: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale the gradients in place so that their global L2 norm is at most ``max_norm``.

    The same rule as ``torch.nn.utils.clip_grad_norm_`` (coefficient max_norm / (norm + 1e-6),
    capped at 1) in a few foreach ops without its per-device grouping: about half its cost on
    a small network, where clipping is a tenth of an update. On the CPU, where reading the
    coefficient costs no device sync, gradients already within the bound are left untouched
    (scaling them by the capped coefficient 1.0 would not change them). Returns the norm
    before clipping.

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
    """

    loss: float
    learning_rate: float
    values: Mapping[str, float]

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


class DQNAgent:
    """An agent composed of a Q-network, an update rule, a target updater and an exploration.

    ``q_network`` may be any ``nn.Module``; its output shape is the rule's business (the TD
    rule expects ``[batch, n_actions]``; acting takes the argmax of ``q_values``).
    ``n_actions`` a sequence (MultiDiscrete actions, one count per dimension): the network
    gives ``[batch, branches, max count]`` (``BranchingHead``), acting takes the argmax per
    branch, and epsilon-greedy makes whole actions random, each branch's sub-action uniform
    over its real ones. The update
    rule defaults to ``TDRule(target_rule, loss_fn)`` (Double DQN with the Huber loss).
    ``replay`` is only needed by ``update()`` (sample + learn + priorities); ``learn(batch)``
    takes batches from anywhere. ``learns=False`` makes an actor: no optimizer, target or
    rule; it acts, saves and loads its network.

    Acting and ``predict`` compute small MLP Q-networks on the CPU in numpy, on views of the
    live parameters (``dqnlib.networks.numpy_forward``: a few times faster than a torch forward
    at a few envs, the same actions), and every other network through torch;
    ``numpy_acting=False`` keeps them all on torch.

    Noisy layers (``dqnlib.networks.noisy_layers``: any module with ``resample_noise``) get a
    new sample before every acting step in train mode (one sample shared by all the envs of
    that step) and before every update, the target network's independently of the online's.

    Args:
        q_network: The online Q-network (any ``nn.Module``), moved to ``device``; its target network
            is a deep copy.
        n_actions: The number of actions (a Discrete space), or one count per dimension
            (MultiDiscrete).
        replay: Where ``update()`` samples from; None for an agent given its batches
            (``learn(batch)``) or one that only acts.
        optimizer: The optimizer of ``q_network``'s parameters; None: Adam with lr 1e-3 and torch's
            default eps (1e-8), fused on CPU and CUDA (``build_agent`` passes one with the config's
            ``agent.lr``/``agent.adam_eps``).
        update_rule: The learning math; None: ``TDRule(target_rule, loss_fn)``.
        target_rule: The TD target of the default rule; None: ``DoubleDQNTarget()``. Not with
            ``update_rule``.
        loss_fn: The TD loss of the default rule; None: ``huber_loss``. Not with ``update_rule``.
        target_updater: When and how the target network follows the online one, called after each
            update; None: ``HardUpdate(500)`` (a copy every 500 updates).
        exploration: How ``act`` picks actions from the Q-values (e.g. ``EpsilonGreedy``); None:
            greedy.
        batch_size: Rows per batch that ``update()`` samples.
        grad_clip_norm: The global L2 norm gradients are clipped to; None: no clipping.
        device: Where the networks live and learn.
        learns: False makes an actor: no optimizer, update rule or target network.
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
        learns: bool = True,
        numpy_acting: bool = True,
    ) -> None:
        counts = [n_actions] if isinstance(n_actions, (int, np.integer)) else list(n_actions)
        if not counts or min(counts) < 1:
            raise ValueError(f"n_actions must be >= 1 (per branch), got {n_actions}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if grad_clip_norm is not None and not grad_clip_norm > 0:
            raise ValueError(f"grad_clip_norm must be > 0 or None, got {grad_clip_norm}")
        if update_rule is not None and (target_rule is not None or loss_fn is not None):
            raise ValueError("give update_rule, or target_rule/loss_fn for a TDRule, not both")
        self.device = torch.device(device)
        self.q_network = q_network.to(self.device)
        self._forward = ActingForward(self.device, numpy=numpy_acting)
        self._noisy = noisy_layers(self.q_network)
        self._noisy_target: list[nn.Module] = []
        self.n_actions: int | tuple[int, ...] = (
            int(n_actions) if isinstance(n_actions, (int, np.integer)) else tuple(counts)
        )
        # MultiDiscrete actions: which sub-actions of each branch exist ([branches, width]).
        self._branch_actions = None
        if isinstance(self.n_actions, tuple):
            width = max(counts)
            self._branch_actions = np.arange(width) < np.array(counts)[:, None]
        self.replay = replay
        self.exploration = exploration
        self.batch_size = batch_size
        self.grad_clip_norm = grad_clip_norm
        self.learns = learns
        self.num_updates = 0
        self.lr_schedule: Schedule | None = None
        """A factor of the base learning rate by env step (``schedule_learning_rate``); None:
        the base rate throughout."""
        self._base_lr = 0.0
        self._lr_step = 0
        self.update_rule: UpdateRule | None = None
        self.target_network: nn.Module | None = None
        self.optimizer: torch.optim.Optimizer | None = None
        if not learns:
            return
        kwargs = {} if loss_fn is None else {"loss": loss_fn}
        self.update_rule = update_rule or TDRule(target_rule, **kwargs)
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

    # ----------------------------------------------------------------- acting
    def _q_values(self, obs: Any, training: bool) -> torch.Tensor:
        if self.q_network.training != training:
            self.q_network.train(training)
        if training and self._noisy:
            _resample(self._noisy)
        return self._forward(self.q_network, obs)

    def act(self, obs: Any, step: int, random_env_mask: np.ndarray | None = None) -> np.ndarray:
        """Actions for a batch of observations ``[num_envs, ...]``, with exploration (the
        network in train mode, as while collecting). An ``action_mask`` entry of the
        observations (``dqnlib.spaces``) limits every choice to the allowed actions.

        Args:
            obs: A batch of observations ``[num_envs, ...]``: an array, a structured array or a dict
                of per-entry arrays.
            step: The env step, for the exploration's schedule.
            random_env_mask: ``[num_envs]`` bool, True for the envs that play a fully random
                episode; None: none.

        Returns:
            int64 actions, ``[num_envs]`` (``[num_envs, branches]`` for MultiDiscrete actions).
        """
        mask = mask_of(obs)
        if self.exploration is None:
            return masked_greedy(self._q_values(obs, training=True), mask)
        n_envs = len(obs) if type(obs) is np.ndarray else _batch_size(obs)
        compute = lambda: self._q_values(obs, training=True)  # noqa: E731
        if self._branch_actions is not None:
            branches, width = self._branch_actions.shape
            real = np.broadcast_to(self._branch_actions, (n_envs, branches, width))
            q_values = QValues(compute, n_envs, width, mask=real, branches=branches)
        else:
            q_values = QValues(compute, n_envs, self.n_actions, mask=mask)
        return self.exploration.select(q_values, step, random_env_mask)

    @property
    def numpy_acting(self) -> bool:
        """Whether acting and ``predict`` may compute the network in numpy (see the class)."""
        return self._forward.numpy

    @numpy_acting.setter
    def numpy_acting(self, value: bool) -> None:
        self._forward.numpy = bool(value) and self.device.type == "cpu"

    def predict(self, obs: Any) -> np.ndarray:
        """Greedy actions for a batch of observations, the network in eval mode (no dropout,
        mean weights of noisy layers): for evaluation and deployment. Observations are an
        array, a structured array of a Dict/Tuple space (``ObservationLayout.encode``) or a
        dict of per-entry arrays; an ``action_mask`` entry limits the choice.

        Args:
            obs: A batch of observations ``[batch, ...]``.

        Returns:
            int64 greedy actions, ``[batch]`` (``[batch, branches]`` for MultiDiscrete actions).
        """
        return masked_greedy(self._q_values(obs, training=False), mask_of(obs))

    def epsilon(self, step: int) -> float:
        """The exploration's epsilon at ``step`` (0 without exploration).

        Args:
            step: The env step.

        Returns:
            The epsilon at ``step``.
        """
        return 0.0 if self.exploration is None else float(self.exploration.epsilon(step))

    def random_env_mask(self, episode_indices: np.ndarray) -> np.ndarray | None:
        """Which envs play a fully random episode (None: none).

        Args:
            episode_indices: Each env's 0-based episode index, ``[num_envs]``.

        Returns:
            ``[num_envs]`` bool, or None when no env plays a random episode (no exploration, or one
                without random episodes).
        """
        if self.exploration is None:
            return None
        return self.exploration.random_env_mask(episode_indices)

    # --------------------------------------------------------------- learning
    def tensors(self, batch: Batch, weighted: bool = True) -> TensorBatch:
        """A replay ``Batch`` on the learner's device (weights dropped unless ``weighted``).

        Args:
            batch: The batch a replay sampled.
            weighted: Whether to keep the importance weights (False: ``weights`` is None, every row
                weighs the same).

        Returns:
            The batch's arrays as tensors on ``device`` (an ``action_mask`` observation entry
                becomes ``action_mask``/``next_action_mask``).
        """
        dev = self.device
        obs, next_obs = as_tensors(batch.obs, dev), as_tensors(batch.next_obs, dev)
        action_mask = _optional(batch.action_mask, dev)
        next_action_mask = _optional(batch.next_action_mask, dev)
        if isinstance(obs, dict) and MASK_KEY in obs:  # the mask is an observation entry
            action_mask, next_action_mask = obs[MASK_KEY].bool(), next_obs[MASK_KEY].bool()
        return TensorBatch(
            obs,
            to_tensor(batch.action, dev),
            to_tensor(batch.reward, dev),
            to_tensor(batch.discount, dev),
            next_obs,
            to_tensor(batch.weights, dev) if weighted else None,
            batch.indices,
            batch.partition,
            action_mask,
            next_action_mask,
        )

    def learn(self, batch: Batch | TensorBatch, with_stats: bool = False) -> LearnResult:
        """One gradient step on ``batch``: the rule's loss, the optimizer step (with gradient
        clipping), the target update. Stats are read on the host only ``with_stats``.

        Args:
            batch: A replay batch (converted with ``tensors``) or a ``TensorBatch`` already on
                ``device``.
            with_stats: Whether to read the loss and the rule's stats on the host (one sync).

        Returns:
            The rule's priorities, and the stats when ``with_stats``.

        Raises:
            RuntimeError: If the agent is an actor (``learns=False``).
        """
        if not self.learns:
            raise RuntimeError("this agent is an actor (learns=False): it has no optimizer")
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
        stats = UpdateStats(values[0], self.learning_rate, rule_stats)
        return LearnResult(output.priorities, stats)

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
            RuntimeError: If the agent has no replay, or is an actor (``learns=False``).
        """
        if self.replay is None:
            raise RuntimeError("update() samples from a replay: give one, or call learn(batch)")
        batch = self.replay.sample(self.batch_size, step)
        prioritized = self.replay.uses_priorities
        result = self.learn(self.tensors(batch, weighted=prioritized), with_stats)
        if prioritized and result.priorities is not None:
            self.replay.update_priorities(batch.indices, result.priorities.cpu().numpy())
        return result.stats

    def priorities(self, batch: Batch) -> np.ndarray:
        """Priorities of ``batch``'s rows without learning (an actor's own transitions).

        Args:
            batch: The rows to score (importance weights ignored).

        Returns:
            ``[batch]`` float array of non-negative priorities (the TD rule: |TD error|).

        Raises:
            RuntimeError: If the agent is an actor (``learns=False``).
        """
        if self.update_rule is None:
            raise RuntimeError("this agent is an actor (learns=False): it has no update rule")
        tensors = self.tensors(batch, weighted=False)
        priorities = self.update_rule.priorities(self.q_network, self.target_network, tensors)
        return priorities.abs().cpu().numpy()

    # ------------------------------------------------------- steering (guard)
    @property
    def learning_rate(self) -> float:
        """The first parameter group's learning rate (the base rate times the schedule's
        factor at the last scheduled step)."""
        return float(self.optimizer.param_groups[0]["lr"]) if self.optimizer else 0.0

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
        if self.lr_schedule is not None and self.optimizer is not None:
            self._lr_step = int(step)
            self._apply_learning_rate()

    def _apply_learning_rate(self) -> None:
        factor = 1.0 if self.lr_schedule is None else self.lr_schedule(self._lr_step)
        for group in self.optimizer.param_groups:
            group["lr"] = self._base_lr * factor

    def snapshot(self) -> dict[str, Any]:
        """A deep copy of what learning changes (networks, optimizer, update count)."""
        return copy.deepcopy(self._learning_state())

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """Go back to a ``snapshot()``.

        Args:
            snapshot: What ``snapshot()`` returned (its ``num_updates`` is not restored).
        """
        self.q_network.load_state_dict(snapshot["q_network"])
        if self.target_network is not None:
            self.target_network.load_state_dict(snapshot["target_network"])
        if self.optimizer is not None:
            self.optimizer.load_state_dict(snapshot["optimizer"])

    def _learning_state(self) -> dict[str, Any]:
        return {
            "q_network": self.q_network.state_dict(),
            "target_network": (
                None if self.target_network is None else self.target_network.state_dict()
            ),
            "optimizer": None if self.optimizer is None else self.optimizer.state_dict(),
            "num_updates": self.num_updates,
        }

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimizer, counters, exploration and torch's random state (the replay is
        saved by its owner: ``Trainer.state_dict``)."""
        return {
            **self._learning_state(),
            "exploration": self.exploration.state_dict() if self.exploration else None,
            "torch_rng": torch.get_rng_state(),
            "base_lr": self._base_lr,
            "lr_step": self._lr_step,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.restore(state)
        self.num_updates = int(state["num_updates"])
        if self.optimizer is not None:  # a checkpoint from before the schedule: its lr
            self._base_lr = float(state.get("base_lr", self.learning_rate))
            self._lr_step = int(state.get("lr_step", 0))
        if self.exploration is not None and state.get("exploration") is not None:
            self.exploration.load_state_dict(state["exploration"])
        torch.set_rng_state(state["torch_rng"])


def _zero_grad(optimizer: torch.optim.Optimizer) -> None:
    """``optimizer.zero_grad(set_to_none=True)``: what torch's does (every optimized
    parameter's grad set to None) without its profiler scope and foreach bookkeeping, a
    percent or two of a small network's update; an optimizer class with a ``zero_grad`` of
    its own gets its own call."""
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


def _batch_size(obs: Any) -> int:
    """The batch size of a dict of per-entry arrays or a (structured) array."""
    return len(next(iter(obs.values()))) if isinstance(obs, Mapping) else len(obs)
