"""``CheckpointCallback``: the trainer's state saved every N env steps, at an episode boundary
where one env makes that possible, and at the end."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from dqnlib.run.checkpoint import CheckpointManager

if TYPE_CHECKING:
    from dqnlib.training.trainer import Trainer


from dqnlib.training.hooks import Callback, crossed


class CheckpointCallback(Callback):
    """Saves ``trainer.state_dict()`` every ``every_steps`` env steps and at the end.

    With one env a due checkpoint waits for the end of the running episode (at most
    ``every_steps`` more steps), so that resuming reproduces the uninterrupted run exactly.

    Args:
        manager: Where the checkpoints are written (and pruned).
        every_steps: Env steps between checkpoints (>= 1).
        extra: Called with the trainer at each save; its dict is saved under ``"extra"``. None:
            nothing extra.

    Raises:
        ValueError: If ``every_steps`` < 1.
    """

    def __init__(
        self,
        manager: CheckpointManager,
        every_steps: int,
        extra: Callable[[Trainer], dict[str, Any]] | None = None,
    ) -> None:
        if every_steps < 1:
            raise ValueError(f"every_steps must be >= 1, got {every_steps}")
        self.manager = manager
        self.every_steps = every_steps
        self.extra = extra
        self.due_since: int | None = None
        self._last_step = 0
        self.saved_steps: list[int] = []
        self.saved_at_boundary = False
        self.boundary_step: int | None = None

    def on_step(self, trainer: Trainer) -> None:
        """Save when a checkpoint is due (with one env, at the end of the running episode).

        Args:
            trainer: The trainer.
        """
        step = trainer.state.step
        if self.due_since is None and crossed(self._last_step, step, self.every_steps):
            self.due_since = step
        self._last_step = step
        if self.due_since is None:
            return
        at_boundary = trainer.collector.at_episode_boundary
        if at_boundary or step - self.due_since >= self.every_steps:
            self.save(trainer)

    def on_training_end(self, trainer: Trainer) -> None:
        """Save the end of the run, unless one env is caught mid-episode after a checkpoint at
        an episode boundary: that one is kept as the newest, so a ``--resume`` that extends
        the run replays the steps since it and continues exactly as an uninterrupted run of
        the new total would (a mid-episode checkpoint would cut the running episode). A run
        stopped by a callback (e.g. divergence) always saves its end.

        Args:
            trainer: The trainer.
        """
        if self.saved_steps and self.saved_steps[-1] == trainer.state.step:
            return
        collector = trainer.collector
        if (
            collector.num_envs == 1
            and self.saved_at_boundary
            and not collector.at_episode_boundary
            and trainer.state.stop_reason is None
        ):
            return
        self.save(trainer)

    def save(self, trainer: Trainer) -> None:
        """Write a checkpoint now (the callback's own state included).

        Args:
            trainer: The trainer whose ``state_dict()`` is saved.
        """
        self.due_since = None
        step = trainer.state.step
        self.saved_steps.append(step)
        self.saved_at_boundary = trainer.collector.at_episode_boundary
        if self.saved_at_boundary and trainer.collector.num_envs == 1:
            self.boundary_step = step  # the checkpoint an exact resume starts from
        if trainer.logger is not None:  # the rows the checkpoint counts are on the disk first
            trainer.logger.fsync()
        state = trainer.state_dict()
        if self.extra is not None:
            state["extra"] = self.extra(trainer)
        # Pruning never takes the newest boundary checkpoint (one env: resume starts there).
        self.manager.protected = set() if self.boundary_step is None else {self.boundary_step}
        # A divergence stop's healthy networks are where a resume starts, even mid-episode.
        self.manager.save(
            state, step, boundary=self.saved_at_boundary, resume_here=trainer.state.diverged
        )

    def state_dict(self) -> dict[str, Any]:
        """The saved steps and the newest boundary checkpoint."""
        return {
            "last_step": self._last_step,
            "saved_steps": list(self.saved_steps),
            "saved_at_boundary": self.saved_at_boundary,
            "boundary_step": self.boundary_step,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        self._last_step = int(state["last_step"])
        self.saved_steps = [int(s) for s in state["saved_steps"]]
        self.saved_at_boundary = bool(state["saved_at_boundary"])
        self.boundary_step = state["boundary_step"]
        self.manager.protected = set() if self.boundary_step is None else {self.boundary_step}
        self.due_since = None
