"""Learners: when and how a trainer turns collected transitions into gradient steps.

The trainer calls ``learner.learn(trainer)`` after every collector step while learning is on.
``ReplayLearner`` is DQN's shape (updates from a replay on a fixed schedule);
``dqnlib.rollout.RolloutLearner`` is PQN's (epochs over each finished rollout).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import gymnasium as gym

from dqnlib.replay import Replay

if TYPE_CHECKING:
    from dqnlib.loop import Trainer


@runtime_checkable
class Learner(Protocol):
    """``learn(trainer)``: take the gradient steps due after the latest collector step.

    ``replay_for(observation_space, action_space, num_envs, seed)``: the sink the learner
    needs the collector to fill (None: the config's replay). A learner keeps no state of its
    own: what must survive a checkpoint lives in the trainer's replay and counters.
    """

    def learn(self, trainer: Trainer) -> None: ...

    def replay_for(
        self, observation_space: gym.Space, action_space: gym.Space, num_envs: int, seed: int
    ) -> Replay | None: ...


class ReplayLearner:
    """After ``learning_starts`` env steps, ``gradient_steps`` updates (``agent.update``:
    sample, learn, priorities) every ``train_every`` env steps (``TrainConfig``); every
    ``log_every_updates``-th update is logged."""

    def learn(self, trainer: Trainer) -> None:
        s, state, agent = trainer.settings, trainer.state, trainer.agent
        while state.step >= state.next_update_step:
            state.next_update_step += s.train_every
            for _ in range(s.gradient_steps):
                log_now = (agent.num_updates + 1) % s.log_every_updates == 0
                trainer.record_update(agent.update(state.step, with_stats=log_now))

    def replay_for(
        self, observation_space: Any, action_space: Any, num_envs: int, seed: int
    ) -> None:
        return None

    def __repr__(self) -> str:
        return "ReplayLearner()"
