"""Rate control of a distributed run: a target replay ratio with backpressure both ways."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RateControl:
    """Keeps ``updates`` near ``ratio * (env_steps - learning_starts)``.

    The learner may update only while it is behind that target (so it never runs away on a
    replay that is not growing), and the actors may send only while the env steps are less
    than ``lead`` steps ahead of what the learner has consumed (so they never run away from
    a slow learner); before ``learning_starts`` env steps only the actors run.

    Args:
        ratio: The target updates per env step (> 0).
        learning_starts: Env steps before the first update (>= 0).
        lead: Env steps the actors may be ahead of what the learner has consumed (>= 1).

    Raises:
        ValueError: If a value is out of its range.
    """

    ratio: float
    learning_starts: int = 0
    lead: int = 100

    def __post_init__(self) -> None:
        if not self.ratio > 0 or self.learning_starts < 0 or self.lead < 1:
            raise ValueError(
                f"ratio must be > 0, learning_starts >= 0 and lead >= 1, got {self.ratio}, "
                f"{self.learning_starts}, {self.lead}"
            )

    def target_updates(self, env_steps: int) -> float:
        """Updates the ratio asks for after ``env_steps``.

        Args:
            env_steps: Env steps taken so far, over all actors.

        Returns:
            ``ratio * max(0, env_steps - learning_starts)``.
        """
        return self.ratio * max(0, env_steps - self.learning_starts)

    def learner_may_update(self, env_steps: int, updates: int) -> bool:
        """Whether the learner is behind the ratio (and past ``learning_starts``).

        Args:
            env_steps: Env steps taken so far, over all actors.
            updates: Learner updates done so far.

        Returns:
            True if ``env_steps >= learning_starts`` and ``updates < target_updates(env_steps)``.
        """
        return env_steps >= self.learning_starts and updates < self.target_updates(env_steps)

    def actors_may_send(self, env_steps: int, updates: int) -> bool:
        """Whether the actors are less than ``lead`` env steps ahead of the learner.

        Args:
            env_steps: Env steps taken so far, over all actors.
            updates: Learner updates done so far.

        Returns:
            True before ``learning_starts`` env steps, after them while ``env_steps`` is below
                ``learning_starts + updates / ratio + lead``.
        """
        if env_steps < self.learning_starts:
            return True
        consumed = self.learning_starts + updates / self.ratio  # env steps the updates cover
        return env_steps < consumed + self.lead
