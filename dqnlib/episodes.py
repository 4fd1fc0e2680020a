"""What a source hands its trainer: a finished episode's record and what one step did; and
what a collector needs of an actor."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from dqnlib.agents import UpdateStats


class Actor(Protocol):
    """What a collector needs from an agent: actions and the exploration's bookkeeping."""

    def act(
        self, obs: np.ndarray, step: int, random_env_mask: np.ndarray | None = None
    ) -> np.ndarray:
        """Actions for a batch of observations, with exploration.

        Args:
            obs: Encoded observations ``[num_envs, ...]``.
            step: The env step.
            random_env_mask: ``[num_envs]`` bool, True for envs in a fully random episode; None:
                none.

        Returns:
            Actions as indices 0..n-1 (the collector adds the action space's ``start``).
        """
        ...

    def epsilon(self, step: int) -> float:
        """The exploration rate at ``step``, logged with each episode.

        Args:
            step: The env step.
        """
        ...

    def random_env_mask(self, episode_indices: np.ndarray) -> np.ndarray | None:
        """Which envs play a fully random episode.

        Args:
            episode_indices: Each env's 0-based episode index, ``[num_envs]``.

        Returns:
            ``[num_envs]`` bool, or None when none does.
        """
        ...


@dataclass(frozen=True)
class EpisodeRecord:
    """A finished training episode; ``row()`` is its line in episodes.csv (same names).

    Args:
        episode: The episode's 0-based number, in order of finishing.
        step: The env step (steps kept) when it finished.
        episode_return: Its undiscounted return.
        length: Its length in env steps.
        epsilon: The exploration rate when it finished.
        random: Whether it was a fully random episode.
        key: Its partition key (from the reset info's ``key_info``); None: none.
        score: The sum of the info's ``score_info`` field (e.g. the unclipped reward); None when the
            env reports none.
        extra: Further columns (the trainer's replay fill levels); default empty.
    """

    episode: int
    step: int
    episode_return: float
    length: int
    epsilon: float
    random: bool
    key: Any = None
    score: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        """The CSV row: every field, ``key`` and ``score`` only when set, ``extra`` flattened."""
        row = {
            "episode": self.episode,
            "step": self.step,
            "episode_return": self.episode_return,
            "length": self.length,
            "epsilon": self.epsilon,
            "random": self.random,
        }
        if self.key is not None:
            row["key"] = self.key
        if self.score is not None:
            row["score"] = self.score
        row.update(self.extra)
        return row


@dataclass
class StepOutcome:
    """What one step of a source did: env steps kept, episodes finished, rewards kept, and,
    from a source that learns itself (a distributed run), its logged updates, events and
    further log rows.

    Args:
        kept: Env steps kept (all but the dropped non-finite ones).
        episodes: The episodes that finished on the step.
        max_abs_reward: The largest |reward| kept.
        done: ``[num_envs]`` bool, True where an episode ended (reset later by ``reset_finished``);
            None from a source whose envs reset themselves.
        updates: The stats of the logged updates the source made (none from a collector).
        events: ``(kind, fields)`` rows for events.csv (an actor lost...).
        rows: ``(table, row)`` rows for other logs (throughput.csv).
        stop_reason: Why the source cannot go on (every actor of a distributed run died);
            the trainer ends the run there as a stop (a checkpoint, model.pt), and a resume
            continues it.
    """

    kept: int
    episodes: list[EpisodeRecord]
    max_abs_reward: float
    done: np.ndarray | None = None
    updates: Sequence[UpdateStats] = ()
    events: Sequence[tuple[str, dict[str, Any]]] = ()
    rows: Sequence[tuple[str, dict[str, Any]]] = ()
    stop_reason: str | None = None
