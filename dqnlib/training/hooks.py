"""The hooks a trainer calls: the ``TrainerCallback`` protocol, the ``Callback`` base with
every hook a no-op, what an evaluation reports, and ``crossed`` (an "every N steps" test)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from dqnlib.episodes import EpisodeRecord
    from dqnlib.training.trainer import Trainer


@dataclass(frozen=True)
class EvalResult:
    """One greedy evaluation: the mean and spread of ``returns`` at env step ``step``.

    Args:
        step: The env step of the evaluation.
        returns: Each episode's undiscounted return.
        seconds: Wall-clock seconds it took.
    """

    step: int
    returns: tuple[float, ...]
    seconds: float

    @property
    def mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        return float(np.std(self.returns))


@runtime_checkable
class TrainerCallback(Protocol):
    """What the trainer calls on a callback: the five hooks and the state round trip.

    Any object with these methods works; subclass ``Callback`` to get no-op defaults.
    """

    def on_training_start(self, trainer: Trainer) -> None:
        """Called once before the first env step.

        Args:
            trainer: The trainer.
        """
        ...

    def on_step(self, trainer: Trainer) -> None:
        """Called after every vector-env step.

        Args:
            trainer: The trainer.
        """
        ...

    def on_episode_end(self, trainer: Trainer, episode: EpisodeRecord) -> None:
        """Called once per finished training episode.

        Args:
            trainer: The trainer.
            episode: The finished episode.
        """
        ...

    def on_eval(self, trainer: Trainer, result: EvalResult) -> None:
        """Called after each greedy evaluation.

        Args:
            trainer: The trainer.
            result: The evaluation.
        """
        ...

    def on_training_end(self, trainer: Trainer) -> None:
        """Called once when the loop ends.

        Args:
            trainer: The trainer.
        """
        ...

    def state_dict(self) -> dict[str, Any]:
        """Progress to save in a checkpoint."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        ...


class Callback:
    """The ``TrainerCallback`` protocol with no-op hooks; override the ones you need.

    Hooks get the ``Trainer``, whose ``state`` a callback may change: ``state.stop = True``
    ends training, ``state.learning = False`` stops gradient updates but keeps acting.
    """

    def on_training_start(self, trainer: Trainer) -> None:
        """Called once before the first env step.

        Args:
            trainer: The trainer.
        """

    def on_step(self, trainer: Trainer) -> None:
        """Called after every vector-env step (``trainer.state.step`` is already advanced).

        Args:
            trainer: The trainer.
        """

    def on_episode_end(self, trainer: Trainer, episode: EpisodeRecord) -> None:
        """Called once per finished training episode.

        Args:
            trainer: The trainer.
            episode: The finished episode.
        """

    def on_eval(self, trainer: Trainer, result: EvalResult) -> None:
        """Called after each greedy evaluation.

        Args:
            trainer: The trainer.
            result: The evaluation.
        """

    def on_training_end(self, trainer: Trainer) -> None:
        """Called once when the loop ends (also when stopped early).

        Args:
            trainer: The trainer.
        """

    def state_dict(self) -> dict[str, Any]:
        """Progress to save in a checkpoint."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """


def crossed(previous_step: int, step: int, every: int) -> bool:
    """True when a multiple of ``every`` lies in ``(previous_step, step]``.

    Args:
        previous_step: The step before.
        step: The step now.
        every: The period (<= 0: never).
    """
    return every > 0 and step // every > previous_step // every
