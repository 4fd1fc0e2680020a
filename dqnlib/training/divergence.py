"""Divergence guard: notice Q-values running away and stop, or roll back and lower the rate."""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from dqnlib.config.running import DivergenceConfig
from dqnlib.spaces import ABSURD
from dqnlib.training.hooks import Callback

if TYPE_CHECKING:
    from dqnlib.training.trainer import Trainer


def q_bound(reward_bound: float, gamma: float, margin: float) -> float:
    """``margin * r_max / (1 - gamma)``: no return can exceed ``r_max / (1 - gamma)``.

    Args:
        reward_bound: r_max, the largest |reward| per step.
        gamma: The discount factor (>= 1: no bound).
        margin: The factor over the largest possible |return|.

    Returns:
        The bound (infinite for gamma >= 1).
    """
    if gamma >= 1.0:
        return math.inf
    return margin * reward_bound / (1.0 - gamma)


def parameters_finite(module: torch.nn.Module) -> bool:
    """Whether every parameter of ``module`` is finite, read from their norms in one pass (a
    parameter so large that its norm overflows counts as not finite: it has diverged).

    Args:
        module: The network whose parameters are checked.
    """
    norms = torch._foreach_norm([p.detach() for p in module.parameters()])
    return bool(torch.isfinite(torch.stack(norms)).all())


OUTLIER_FACTOR = 1e4
"""A reward this many times the largest |reward| of the recent window is an outlier; a task's
sparse bonus stays below it (the picking arm's +1000 over its 2-5 lift and stuck terms)."""


class RewardScale:
    """A robust scale of the rewards (the ``quantile`` of the non-zero per-step largest
    |reward| over the last ``window`` such steps: the guard's r_max) and what is reported.

    A reward above ``ABSURD`` is absurd from the first step; it is reported and kept out of
    the window, so it can neither set the scale nor hide later ones. Once ``min_seen``
    non-zero rewards are in the window, one above ``outlier_factor`` times the window's
    largest is an outlier. Neither stops a run.

    Args:
        window: The number of recent non-zero steps the scale is over.
        quantile: The quantile taken, in [0, 1].
        outlier_factor: How many times the window's largest |reward| an outlier exceeds.
        min_seen: Non-zero rewards seen before outliers are looked for.
    """

    def __init__(
        self,
        window: int = 10_000,
        quantile: float = 0.99,
        outlier_factor: float = OUTLIER_FACTOR,
        min_seen: int = 100,
    ) -> None:
        self.values = np.zeros(window)
        self.count = 0
        self.quantile, self.outlier_factor, self.min_seen = quantile, outlier_factor, min_seen
        self.current = 0.0
        self.largest = 0.0
        """The largest |reward| in the window."""

    def add(self, value: float) -> str | None:
        """Record one step's largest |reward|; say whether it is absurd or an outlier.

        Args:
            value: The step's largest |reward| (0 is not recorded).

        Returns:
            "absurd", "outlier" or None.
        """
        if value <= 0.0:
            return None
        if value > ABSURD:
            return "absurd"
        seen = min(self.count, len(self.values))
        outlier = seen >= self.min_seen and value > self.outlier_factor * self.largest
        slot = self.count % len(self.values)
        dropped, self.values[slot] = self.values[slot], value
        self.count += 1
        if value >= self.largest:
            self.largest = value
        elif dropped >= self.largest:  # the largest left the window
            self.largest = float(self.values[: min(self.count, len(self.values))].max())
        if self.count <= 100 or self.count % 1_000 == 0:
            self.current = self.scale()
        return "outlier" if outlier else None

    def scale(self) -> float:
        """The scale now (0 before any non-zero reward)."""
        n = min(self.count, len(self.values))
        return float(np.quantile(self.values[:n], self.quantile)) if n else 0.0

    def state_dict(self) -> dict[str, Any]:
        """The window, count and current scale."""
        return {"values": self.values.copy(), "count": self.count, "current": self.current}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.values = np.asarray(state["values"], dtype=np.float64).copy()
        self.count, self.current = int(state["count"]), float(state["current"])
        seen = min(self.count, len(self.values))
        self.largest = float(self.values[:seen].max()) if seen else 0.0


class DivergenceGuard(Callback):
    """Checks each logged update (every ``log_every_updates``) for divergence.

    Diverged: a non-finite loss or parameter, or ``max |Q|`` (the rule's ``q_max_abs`` stat,
    when it reports one) above ``q_bound(r_max, gamma, margin)`` for ``patience`` checks in a
    row, where ``r_max`` is ``reward_bound`` or else a robust scale of the rewards seen
    (``RewardScale``: the 0.99 quantile of the non-zero per-step largest |reward| over the last
    10,000 such steps). Then ``action="stop"`` ends the run with ``state.stop_reason`` saying
    why; ``"rollback"`` restores the networks and the optimizer from the last healthy check (or
    the start of training), multiplies the learning rate by ``lr_factor`` and continues (at
    most ``max_rollbacks`` times, then stops). Absurd and outlier rewards (``RewardScale``)
    are written to events.csv; they never stop a run by themselves.

    Args:
        gamma: The agent's discount factor (1.0: only non-finite values are checked, with a
            warning).
        settings: The guard's settings; None: ``DivergenceConfig()`` (stop, margin 2, patience 3).

    Raises:
        ConfigError: If ``settings`` is invalid.
        ValueError: If ``settings.action`` is "off".
    """

    def __init__(self, gamma: float, settings: DivergenceConfig | None = None) -> None:
        settings = DivergenceConfig() if settings is None else settings
        settings.validate()
        if settings.action == "off":
            raise ValueError("divergence action 'off' means no guard: do not add one")
        self.gamma = gamma
        self.settings = settings
        self.action = settings.action
        self.margin = settings.margin
        self.reward_bound = settings.reward_bound
        self.patience = settings.patience
        self.lr_factor = settings.lr_factor
        self.max_rollbacks = settings.max_rollbacks
        self.over_bound = 0
        self.rollbacks = 0
        self.events: list[dict[str, Any]] = []
        self._checked: object = None
        self._good: dict[str, Any] | None = None
        self.restored_update: int | None = None
        """On a stop: the update whose healthy networks were restored."""
        self.rewards = RewardScale()
        if gamma >= 1.0:
            warnings.warn(
                "returns.gamma is 1.0: returns have no bound r_max / (1 - gamma), so the "
                "divergence guard checks only for non-finite values",
                stacklevel=2,
            )

    def bound(self, trainer: Trainer) -> float:
        """The |Q| bound now (infinite until a non-zero reward has been seen).

        Args:
            trainer: The trainer.

        Returns:
            ``q_bound(r_max, gamma, margin)``, or infinity.
        """
        r_max = self.reward_bound or self.rewards.scale()
        return q_bound(r_max, self.gamma, self.margin) if r_max > 0 else math.inf

    def _snapshot(self, trainer: Trainer) -> None:
        self._good = trainer.agent.snapshot()

    def on_training_start(self, trainer: Trainer) -> None:
        """Keep the starting networks as the first healthy snapshot.

        Args:
            trainer: The trainer.
        """
        if self._good is None:
            self._snapshot(trainer)

    def on_step(self, trainer: Trainer) -> None:
        """Record the step's rewards and check the latest logged update.

        Args:
            trainer: The trainer.
        """
        reward = trainer.last_max_abs_reward
        largest = self.rewards.largest
        kind = self.rewards.add(reward)
        if kind == "absurd":
            trainer.record_event("absurd_reward", reward=reward, above=ABSURD)
        elif kind == "outlier":  # with the largest of the window before it
            trainer.record_event("outlier_reward", reward=reward, largest=largest)
        stats = trainer.last_stats
        if stats is None or stats is self._checked:
            return
        self._checked = stats
        agent = trainer.agent
        if not math.isfinite(stats.loss) or not parameters_finite(agent.q_network):
            self._diverged(trainer, f"non-finite loss ({stats.loss}) or parameters")
            return
        q_max_abs = stats.values.get("q_max_abs")
        if q_max_abs is None:  # the rule reports no |Q|: only finiteness is checked
            self._snapshot(trainer)
            return
        bound = self.bound(trainer)
        self.over_bound = self.over_bound + 1 if q_max_abs > bound else 0
        if self.over_bound >= self.patience:
            self._diverged(
                trainer,
                f"max |Q| {q_max_abs:.4g} above the bound {bound:.4g} "
                f"(= {self.margin} * r_max / (1 - gamma)) for {self.patience} checks in a row",
            )
        elif self.over_bound == 0:
            self._snapshot(trainer)

    def _diverged(self, trainer: Trainer, why: str) -> None:
        agent, state = trainer.agent, trainer.state
        event = {"step": state.step, "update": agent.num_updates, "why": why}
        can_roll_back = self._good is not None and self.rollbacks < self.max_rollbacks
        if self.action == "rollback" and can_roll_back:
            rate = agent.base_learning_rate * self.lr_factor
            agent.restore(self._good)
            agent.set_learning_rate(rate)
            self.rollbacks += 1
            self.over_bound = 0
            event["action"] = f"rolled back, lr -> {agent.base_learning_rate:.3g}"
        else:
            if self._good is not None:  # keep the healthy weights, not the diverged ones
                rate = agent.base_learning_rate  # as lowered by any rollbacks
                agent.restore(self._good)
                agent.set_learning_rate(rate)
                self.restored_update = int(self._good["num_updates"])
            self.over_bound = 0  # the restored networks are the healthy ones
            event["action"] = f"stopped; networks of update {self.restored_update} restored"
            state.stop = True
            state.stop_reason = (
                f"divergence at env step {state.step}: {why}; model.pt and the last checkpoint "
                f"hold the healthy networks of update {self.restored_update}; to continue, "
                "lower agent.lr in config.json and run --resume"
            )
        self.events.append(event)
        trainer.record_event("divergence", **{k: v for k, v in event.items() if k != "step"})

    def healthy_at_end(self) -> dict[str, Any] | None:
        """The healthy snapshot when the run ended over the bound (fewer than ``patience``
        checks in a row, so not stopped), for model.pt; None when the final networks are fine.
        The agent keeps its networks: a resume continues exactly as an uninterrupted run.

        Returns:
            What ``agent.snapshot()`` returned at the last healthy check, or None.
        """
        if self.over_bound == 0 or self.restored_update is not None:
            return None
        return self._good

    def state_dict(self) -> dict[str, Any]:
        """The counters, the reward scale and the healthy snapshot (so a resumed run rolls
        back, or restarts after a stop, from the same networks as an uninterrupted one)."""
        return {
            "over_bound": self.over_bound,
            "rollbacks": self.rollbacks,
            "rewards": self.rewards.state_dict(),
            "good": self._good,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.over_bound = int(state["over_bound"])
        self.rollbacks = int(state["rollbacks"])
        self.rewards.load_state_dict(state["rewards"])
        self._good = state.get("good")  # absent before 0.3: the loaded networks count
