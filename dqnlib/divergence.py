"""Divergence guard: notice Q-values running away and stop, or roll back and lower the rate."""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING, Any, Literal

import torch

from dqnlib.callbacks import Callback

if TYPE_CHECKING:
    from dqnlib.loop import Trainer


def q_bound(reward_bound: float, gamma: float, margin: float) -> float:
    """``margin * r_max / (1 - gamma)``: no return can exceed ``r_max / (1 - gamma)``."""
    if gamma >= 1.0:
        return math.inf
    return margin * reward_bound / (1.0 - gamma)


def _parameters_finite(module: torch.nn.Module) -> bool:
    norms = torch._foreach_norm([p.detach() for p in module.parameters()])
    return bool(torch.isfinite(torch.stack(norms)).all())


class DivergenceGuard(Callback):
    """Checks each logged update (every ``log_every_updates``) for divergence.

    Diverged: a non-finite loss or parameter, or ``max |Q|`` above
    ``q_bound(r_max, gamma, margin)`` for ``patience`` checks in a row, where ``r_max`` is
    ``reward_bound`` or else the largest |reward| seen so far. Then ``action="stop"`` ends the
    run with ``state.stop_reason`` saying why; ``"rollback"`` restores the networks and the
    optimizer from the last healthy check (or the start of training), multiplies the learning
    rate by ``lr_factor`` and continues (at most ``max_rollbacks`` times, then stops).
    """

    def __init__(
        self,
        gamma: float,
        *,
        action: Literal["stop", "rollback"] = "stop",
        margin: float = 2.0,
        reward_bound: float | None = None,
        patience: int = 3,
        lr_factor: float = 0.5,
        max_rollbacks: int = 5,
    ) -> None:
        if action not in ("stop", "rollback"):
            raise ValueError(f"action must be 'stop' or 'rollback', got {action!r}")
        if not margin >= 1.0:
            raise ValueError(f"margin must be >= 1, got {margin}")
        if patience < 1:
            raise ValueError(f"patience must be >= 1, got {patience}")
        if not 0.0 < lr_factor < 1.0:
            raise ValueError(f"lr_factor must be in (0, 1), got {lr_factor}")
        if reward_bound is not None and not reward_bound > 0:
            raise ValueError(f"reward_bound must be > 0 or None, got {reward_bound}")
        self.gamma = gamma
        self.action = action
        self.margin = margin
        self.reward_bound = reward_bound
        self.patience = patience
        self.lr_factor = lr_factor
        self.max_rollbacks = max_rollbacks
        self.over_bound = 0
        self.rollbacks = 0
        self.events: list[dict[str, Any]] = []
        self._checked: object = None
        self._good: dict[str, Any] | None = None

    def bound(self, trainer: Trainer) -> float:
        """The |Q| bound now (infinite until a non-zero reward has been seen)."""
        r_max = self.reward_bound or trainer.state.max_abs_reward
        return q_bound(r_max, self.gamma, self.margin) if r_max > 0 else math.inf

    def _snapshot(self, trainer: Trainer) -> None:
        agent = trainer.agent
        self._good = copy.deepcopy(
            {
                "q_network": agent.q_network.state_dict(),
                "target_network": agent.target_network.state_dict(),
                "optimizer": agent.optimizer.state_dict(),
            }
        )

    def on_training_start(self, trainer: Trainer) -> None:
        if self._good is None:
            self._snapshot(trainer)

    def on_step(self, trainer: Trainer) -> None:
        stats = trainer.last_stats
        if stats is None or stats is self._checked:
            return
        self._checked = stats
        agent = trainer.agent
        if not math.isfinite(stats.loss) or not _parameters_finite(agent.q_network):
            self._diverged(trainer, f"non-finite loss ({stats.loss}) or parameters")
            return
        bound = self.bound(trainer)
        self.over_bound = self.over_bound + 1 if stats.q_max_abs > bound else 0
        if self.over_bound >= self.patience:
            self._diverged(
                trainer,
                f"max |Q| {stats.q_max_abs:.4g} above the bound {bound:.4g} "
                f"(= {self.margin} * r_max / (1 - gamma)) for {self.patience} checks in a row",
            )
        elif self.over_bound == 0:
            self._snapshot(trainer)

    def _diverged(self, trainer: Trainer, why: str) -> None:
        agent, state = trainer.agent, trainer.state
        event = {"step": state.step, "update": agent.num_updates, "why": why}
        can_roll_back = self._good is not None and self.rollbacks < self.max_rollbacks
        if self.action == "rollback" and can_roll_back:
            rates = [group["lr"] * self.lr_factor for group in agent.optimizer.param_groups]
            agent.q_network.load_state_dict(self._good["q_network"])
            agent.target_network.load_state_dict(self._good["target_network"])
            agent.optimizer.load_state_dict(self._good["optimizer"])
            for group, rate in zip(agent.optimizer.param_groups, rates, strict=True):
                group["lr"] = rate
            self.rollbacks += 1
            self.over_bound = 0
            event["action"] = f"rolled back, lr -> {agent.optimizer.param_groups[0]['lr']:.3g}"
        else:
            event["action"] = "stopped"
            state.stop = True
            state.stop_reason = f"divergence at env step {state.step}: {why}"
        self.events.append(event)
        if trainer.logger is not None:
            trainer.logger.log("events", {"kind": "divergence", **event})

    def state_dict(self) -> dict[str, Any]:
        return {"over_bound": self.over_bound, "rollbacks": self.rollbacks}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.over_bound = int(state["over_bound"])
        self.rollbacks = int(state["rollbacks"])
