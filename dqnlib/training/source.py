"""What a trainer runs over: a ``Source`` of env steps (a ``Collector``, a distributed run, or
a dataset: ``dqnlib.offline.source.DatasetSource``, one gradient step a step)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import gymnasium as gym

if TYPE_CHECKING:
    from dqnlib.episodes import StepOutcome


@runtime_checkable
class Source(Protocol):
    """Steps envs and reports what happened; ``dqnlib.collector.Collector`` is one.

    ``learns``: False for a source whose transitions the trainer's update schedule learns
    from (a collector), True for one that learns itself (a distributed run's learner, whose
    step also returns its logged updates); the trainer then sets ``learning`` before each
    step (False: the learner pauses while the actors keep playing). ``step_count`` and
    ``dropped`` count env steps kept and dropped; ``at_episode_boundary`` says where a resume
    is exact; ``env`` gives the spaces.
    """

    learns: bool
    num_envs: int
    step_count: int
    dropped: int

    @property
    def env(self) -> gym.vector.VectorEnv:
        """A vector env of the source (its spaces are the run's)."""
        ...

    @property
    def at_episode_boundary(self) -> bool:
        """Whether every env just ended its episode (where a resume is exact)."""
        ...

    def start(self) -> None:
        """Reset the envs, unless a loaded state already holds them."""
        ...

    def step(self) -> StepOutcome:
        """One step of every env (a distributed run: one round of its actors and learner)."""
        ...

    def final_rows(self) -> list[tuple[str, dict[str, Any]]]:
        """``(table, row)`` rows the source adds to the logs when a run ends (a distributed
        run's last throughput.csv row)."""
        ...

    def reset_finished(self) -> None:
        """Reset the envs whose episode ended on the last step (after the callbacks saw it)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly."""
        ...

    def load_state_dict(self, saved: Mapping[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            saved: What ``state_dict()`` returned.
        """
        ...

    def close(self) -> None:
        """Close the envs (and any processes of the source)."""
        ...
