"""The DQN-family agent: one class composed from a Q-network, a target rule, a loss and a replay."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.exploration import EpsilonGreedy, greedy
from dqnlib.losses import huber_loss
from dqnlib.replay import Batch
from dqnlib.target_update import HardUpdate
from dqnlib.targets import DoubleDQNTarget, TargetRule

LossFn = Callable[..., tuple[torch.Tensor, torch.Tensor]]
TargetUpdater = Callable[[int, nn.Module, nn.Module], bool]


def clip_grad_norm(parameters: list[torch.Tensor], max_norm: float) -> torch.Tensor:
    """Scale the gradients in place so that their global L2 norm is at most ``max_norm``.

    The same rule as ``torch.nn.utils.clip_grad_norm_`` (coefficient max_norm / (norm + 1e-6),
    capped at 1) in a few foreach ops without its per-device grouping: about half its cost on
    a small network, where clipping is a tenth of an update. On the CPU, where reading the
    coefficient costs no device sync, gradients already within the bound are left untouched
    (scaling them by the capped coefficient 1.0 would not change them). Returns the norm
    before clipping.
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
    """What one gradient step measured (read only at the logging interval)."""

    loss: float
    q_mean_abs: float
    q_max_abs: float
    td_error_mean_abs: float
    learning_rate: float


class DQNAgent:
    """DQN, Double DQN and Dueling variants as configurations of one agent.

    The variant is chosen by the parts passed in: ``target_rule`` (``DQNTarget`` or
    ``DoubleDQNTarget`` or any object with the same call), the network (a dueling head or not) and
    the replay (uniform, prioritized, partitioned). ``q_network`` may be any ``nn.Module`` that
    maps a batch of observations to ``[batch, n_actions]``.
    """

    def __init__(
        self,
        q_network: nn.Module,
        n_actions: int,
        replay: Any,
        *,
        optimizer: torch.optim.Optimizer | None = None,
        target_rule: TargetRule | None = None,
        loss_fn: LossFn = huber_loss,
        target_updater: TargetUpdater | None = None,
        exploration: EpsilonGreedy | None = None,
        batch_size: int = 64,
        grad_clip_norm: float | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        if n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {n_actions}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if grad_clip_norm is not None and not grad_clip_norm > 0:
            raise ValueError(f"grad_clip_norm must be > 0 or None, got {grad_clip_norm}")
        self.device = torch.device(device)
        self.q_network = q_network.to(self.device)
        self.target_network = copy.deepcopy(self.q_network).requires_grad_(False)
        self.n_actions = n_actions
        self.replay = replay
        self.optimizer = optimizer or torch.optim.Adam(
            self.q_network.parameters(), lr=1e-3, fused=self.device.type in ("cpu", "cuda") or None
        )
        self.target_rule = target_rule or DoubleDQNTarget()
        self.loss_fn = loss_fn
        self.target_updater = target_updater or HardUpdate(500)
        self.exploration = exploration
        self.batch_size = batch_size
        self.grad_clip_norm = grad_clip_norm
        self._trained_parameters = [p for p in self.q_network.parameters() if p.requires_grad]
        self.num_updates = 0

    # ----------------------------------------------------------------- acting
    def _q_values(self, obs: np.ndarray) -> torch.Tensor:
        with torch.no_grad():
            return self.q_network(torch.as_tensor(obs, device=self.device))

    def act(
        self, obs: np.ndarray, step: int, random_env_mask: np.ndarray | None = None
    ) -> np.ndarray:
        """Actions for a batch of observations ``[num_envs, ...]``, with exploration.

        With `EpsilonGreedy` the network runs only when some env acts greedily; any other
        exploration object gets the Q-values as a tensor.
        """
        if self.exploration is None:
            return greedy(self._q_values(obs))
        if type(self.exploration).select is EpsilonGreedy.select:
            shape = (len(obs), self.n_actions)
            return self.exploration.select(
                lambda: self._q_values(obs), step, random_env_mask, shape
            )
        return self.exploration.select(self._q_values(obs), step, random_env_mask)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions for a batch of observations (for evaluation and deployment)."""
        return greedy(self._q_values(obs))

    # --------------------------------------------------------------- learning
    def _tensors(self, batch: Batch, weighted: bool) -> tuple[torch.Tensor | None, ...]:
        dev = self.device
        return (
            torch.as_tensor(batch.obs, device=dev),
            torch.as_tensor(batch.action, device=dev),
            torch.as_tensor(batch.reward, device=dev),
            torch.as_tensor(batch.discount, device=dev),
            torch.as_tensor(batch.next_obs, device=dev),
            torch.as_tensor(batch.weights, device=dev) if weighted else None,
        )

    def update(self, step: int = 0, with_stats: bool = False) -> UpdateStats | None:
        """One gradient step on a sampled batch; updates priorities (when the replay's
        ``uses_priorities`` is not False) and the target network.

        Returns ``UpdateStats`` when ``with_stats`` (costs a few host syncs), else ``None``.
        """
        batch = self.replay.sample(self.batch_size, step)
        # A replay that ignores priorities samples uniformly: its weights are all ones, so the
        # loss gets None (the same mean, without a multiply and its backward node).
        prioritized = getattr(self.replay, "uses_priorities", True)
        obs, action, reward, discount, next_obs, weights = self._tensors(batch, prioritized)
        with torch.no_grad():
            q_next_target = self.target_network(next_obs)
            q_next_online = self.q_network(next_obs) if self.target_rule.needs_online_next else None
            target = self.target_rule(reward, discount, q_next_target, q_next_online)
        q_all = self.q_network(obs)
        q_taken = q_all.gather(1, action.long().unsqueeze(1)).squeeze(1)
        loss, td_error = self.loss_fn(q_taken, target, weights)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.grad_clip_norm is not None:
            clip_grad_norm(self._trained_parameters, self.grad_clip_norm)
        self.optimizer.step()
        if prioritized:
            self.replay.update_priorities(batch.indices, td_error.abs().cpu().numpy())
        self.num_updates += 1
        self.target_updater(self.num_updates, self.q_network, self.target_network)
        if not with_stats:
            return None
        q_abs = q_all.detach().abs()
        return UpdateStats(
            loss=float(loss.item()),
            q_mean_abs=float(q_abs.mean().item()),
            q_max_abs=float(q_abs.max().item()),
            td_error_mean_abs=float(td_error.abs().mean().item()),
            learning_rate=float(self.optimizer.param_groups[0]["lr"]),
        )

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimizer, counters, exploration and replay state."""
        return {
            "q_network": self.q_network.state_dict(),
            "target_network": self.target_network.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "num_updates": self.num_updates,
            "exploration": self.exploration.state_dict() if self.exploration else None,
            "replay": self.replay.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved."""
        self.q_network.load_state_dict(state["q_network"])
        self.target_network.load_state_dict(state["target_network"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.num_updates = int(state["num_updates"])
        if self.exploration is not None and state.get("exploration") is not None:
            self.exploration.load_state_dict(state["exploration"])
        self.replay.load_state_dict(state["replay"])
