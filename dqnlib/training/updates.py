"""Update schedules: when and how collected transitions become the learner's gradient steps.

A schedule owns its state (what is due next) and returns the stats of the updates it logged;
the trainer calls ``learn`` after every step of its source while learning is on.
``ReplaySchedule`` is DQN's shape (updates from a replay on a fixed schedule);
``dqnlib.training.rollout.RolloutSchedule`` is PQN's (epochs over each finished rollout).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import gymnasium as gym

from dqnlib.config import TrainConfig
from dqnlib.replay import Replay

if TYPE_CHECKING:
    from dqnlib.agents import DQNAgent, UpdateStats


@runtime_checkable
class UpdateSchedule(Protocol):
    """``learn(step, agent, replay)``: the gradient steps due at env step ``step``.

    ``replay_for(observation_space, action_space, num_envs, seed)``: the sink the schedule
    needs the collector to fill (None: the config's replay). ``state_dict`` /
    ``load_state_dict``: what is due next, for checkpoints.
    """

    def learn(self, step: int, agent: DQNAgent, replay: Replay) -> list[UpdateStats]:
        """Take the gradient steps due at ``step``; the stats of those logged.

        Args:
            step: The env steps collected so far.
            agent: The agent that learns (``update`` samples its replay; ``learn`` takes a batch).
            replay: What the collector fills.
        """
        ...

    def replay_for(
        self, observation_space: gym.Space, action_space: gym.Space, num_envs: int, seed: int
    ) -> Replay | None:
        """The sink the collector should fill for this schedule.

        Args:
            observation_space: The env's single observation space.
            action_space: The env's single action space.
            num_envs: The number of parallel envs.
            seed: The run's seed for the sink's generator.

        Returns:
            The sink, or None for the config's replay.
        """
        ...

    def state_dict(self) -> dict[str, Any]:
        """What is due next."""
        ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            state: What ``state_dict()`` returned.
        """
        ...


class ReplaySchedule:
    """After ``learning_starts`` env steps, ``gradient_steps`` updates (``agent.update``:
    sample, learn, priorities) every ``train_every`` env steps; every
    ``log_every_updates``-th update is logged. Learns branching (MultiDiscrete) agents.

    Args:
        settings: The ``train`` section (``learning_starts``, ``train_every``,
            ``gradient_steps``, ``log_every_updates``); None: its defaults.
    """

    branching = True

    def __init__(self, settings: TrainConfig | None = None) -> None:
        self.settings = TrainConfig() if settings is None else settings
        self.next_update_step = max(self.settings.learning_starts, 1)
        """The env step the next update phase is due at."""

    def learn(self, step: int, agent: DQNAgent, replay: Replay) -> list[UpdateStats]:
        """Run the update phases due at ``step``.

        Args:
            step: The env steps collected so far.
            agent: The agent; ``agent.update`` samples its own replay.
            replay: The replay the collector fills (the agent's).

        Returns:
            The stats of the logged updates.
        """
        s, logged = self.settings, []
        while step >= self.next_update_step:
            self.next_update_step += s.train_every
            for _ in range(s.gradient_steps):
                log_now = (agent.num_updates + 1) % s.log_every_updates == 0
                stats = agent.update(step, with_stats=log_now)
                if stats is not None:
                    logged.append(stats)
        return logged

    def replay_for(self, *_: Any) -> None:
        """None: the config's replay holds what this schedule samples."""
        return None

    def state_dict(self) -> dict[str, Any]:
        """The env step the next update phase is due at."""
        return {"next_update_step": self.next_update_step}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.next_update_step = int(state["next_update_step"])

    def __repr__(self) -> str:
        return "ReplaySchedule()"
