"""The tool point's path to its target, within a speed and an acceleration limit.

Each control period the path's point (the reference the controller solves the IK for) moves
at one velocity: the velocity that would reach the target this period, capped at the speed
limit and at the speed from which braking by the acceleration limit, one period at a time,
still stops at the target (so the point never passes a target that stopped), and changed
from the last period's by at most the acceleration limit times the period.
"""

from __future__ import annotations

import math

import numpy as np


class ToolPath:
    """A point heading for a target with bounded speed and acceleration, one period at a time.

    Args:
        period: the control period (s).
        speed: largest speed (m/s).
        acceleration: largest acceleration (m/s^2).
    """

    def __init__(self, period: float, speed: float, acceleration: float) -> None:
        self.period = period
        self.speed = speed
        self.acceleration = acceleration
        self.point = np.zeros(3)
        self.velocity = np.zeros(3)

    def reset(self, point: np.ndarray) -> None:
        """Rest at ``point``."""
        self.point = np.array(point, float)
        self.velocity = np.zeros(3)

    def advance(self, target: np.ndarray) -> np.ndarray:
        """Move one period towards ``target`` and return the path's new point.

        Args:
            target: where the path heads (m).

        Returns:
            The new point (m), a copy.
        """
        offset = np.asarray(target, float) - self.point
        distance = float(np.linalg.norm(offset))
        brake = self.acceleration * self.period  # the largest change of velocity per period
        if distance > 0.0:
            # braking a * T per period from v covers at most (v + a * T / 2)^2 / (2 a), so
            # below sqrt(2 a d) - a T / 2 the point stops within d; or it gets there this
            # period at a speed it can drop in one
            stopping = max(
                math.sqrt(2.0 * self.acceleration * distance) - 0.5 * brake,
                min(distance / self.period, brake),
            )
            pace = min(distance / self.period, self.speed, stopping)
            wanted = offset * (pace / distance)
        else:
            wanted = np.zeros(3)
        change = wanted - self.velocity
        size = float(np.linalg.norm(change))
        if size > brake:
            change *= brake / size
        self.velocity = self.velocity + change
        self.point = self.point + self.velocity * self.period
        return self.point.copy()

    def stopping_point(self) -> np.ndarray:
        """Where the point comes to rest braking at the acceleration limit from now (m)."""
        speed = float(np.linalg.norm(self.velocity))
        return self.point + self.velocity * (speed / (2.0 * self.acceleration))
