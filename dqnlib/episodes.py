"""What a source hands its trainer: a finished episode's record and what one step did; what
a collector needs of an actor, and what it checks in each step (``StepCheck``)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dqnlib.spaces import ObservationLayout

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


class NonFiniteError(ValueError):
    """The environment returned a NaN or infinite reward or observation."""


class StepCheck:
    """What a collector checks in each step's rewards and observations.

    A non-finite reward or observation raises ``NonFiniteError`` naming the env and the entry
    (``nonfinite="raise"``), or its transition is dropped (``"drop"``: ``keep`` returns the
    mask). A finite observation above ``spaces.ABSURD`` in size is kept, and reported as an
    ``absurd_observation`` event (the env, the entry, its value, how many steps had one): the
    first time, then at most once per ``report_every`` env steps.

    Args:
        layout: The observation layout.
        nonfinite: "raise" or "drop".
        report_every: Env steps between two reports of absurd observations.
    """

    def __init__(self, layout: ObservationLayout, nonfinite: str, report_every: int = 10_000):
        self.layout, self.nonfinite, self.report_every = layout, nonfinite, report_every
        self.absurd_steps = 0
        self.reported_at: int | None = None
        self.events: list[tuple[str, dict[str, Any]]] = []

    def keep(self, reward: np.ndarray, next_obs: np.ndarray, step: int) -> np.ndarray | None:
        """None when every transition is kept; in drop mode, the mask of those kept.

        Args:
            reward: ``[num_envs]`` rewards.
            next_obs: The encoded next observations.
            step: The env step (for the messages and reports).

        Returns:
            None, or the ``[num_envs]`` keep-mask.

        Raises:
            NonFiniteError: On a non-finite value in "raise" mode.
        """
        # One sum each first: the few rewards in Python, the observations' squares in numpy.
        if math.isfinite(sum(np.asarray(reward).tolist())) and self.layout.all_sane(next_obs):
            return None
        bad_reward, bad_obs = ~np.isfinite(reward), self.layout.nonfinite(next_obs)
        if not (bad_reward.any() or bad_obs.any()):
            self._report_absurd(next_obs, step)
            return None
        env = int(np.flatnonzero(bad_reward | bad_obs)[0])
        if bad_reward[env]:
            field_name, detail = "reward", f"reward {reward[env]!r}"
        else:
            entry, value = self.layout.first_entry(next_obs, env)
            field_name, detail = "observation", f"entry {entry} is {value!r}"
        if self.nonfinite == "raise":
            raise NonFiniteError(
                f"env {env} returned a non-finite {field_name} at env step {step} ({detail}); "
                "set train.nonfinite='drop' to skip such transitions"
            )
        return ~(bad_reward | bad_obs)

    def _report_absurd(self, next_obs: np.ndarray, step: int) -> None:
        rows = np.flatnonzero(self.layout.absurd(next_obs))
        if not len(rows):  # many large values, none absurd
            return
        self.absurd_steps += 1
        if self.reported_at is not None and step - self.reported_at < self.report_every:
            return
        self.reported_at = step
        entry, value = self.layout.first_entry(next_obs, int(rows[0]), absurd=True)
        fields = {"env": int(rows[0]), "entry": entry, "value": value}
        self.events.append(("absurd_observation", {**fields, "steps_with_one": self.absurd_steps}))

    def take_events(self) -> list[tuple[str, dict[str, Any]]]:
        """The reports since the last call."""
        events, self.events = self.events, []
        return events

    def state_dict(self) -> dict[str, Any]:
        """The report counters."""
        return {"absurd_steps": self.absurd_steps, "reported_at": self.reported_at}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()`` (empty: a checkpoint from before the counters).

        Args:
            state: What ``state_dict()`` returned.
        """
        self.absurd_steps = int(state.get("absurd_steps", 0))
        self.reported_at = state.get("reported_at")
