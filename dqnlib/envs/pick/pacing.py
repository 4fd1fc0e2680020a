"""Pacing a simulated robot to its control period in real time, and measuring its jitter."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


class Pacer:
    """Waits until each control period is over by the wall clock, as a real robot's
    streaming interface does, and records how long each period took.

    Args:
        period: the control period (s).
        clock: a monotonic clock (s).
        sleep: waits a number of seconds.
    """

    def __init__(
        self,
        period: float,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.period = period
        self._clock, self._sleep = clock, sleep
        self._next = self._last = 0.0
        self.periods: list[float] = []

    def start(self) -> None:
        """Start the first period now (and forget the periods before)."""
        self._last = self._clock()
        self._next = self._last + self.period
        self.periods = []

    def wait(self) -> None:
        """Return when the current period is over; a late period does not shorten the next."""
        now = self._clock()
        if now < self._next:
            self._sleep(self._next - now)
            now = self._clock()
        self.periods.append(now - self._last)
        self._last = now
        self._next = max(self._next, now) + self.period

    def jitter(self) -> dict[str, float]:
        """How the periods kept so far kept to the control period.

        Returns:
            ``mean`` and ``std`` of the periods, ``worst`` largest deviation from the
            period (s), ``periods`` their number (all 0 before the first).
        """
        if not self.periods:
            return {"mean": 0.0, "std": 0.0, "worst": 0.0, "periods": 0}
        periods = np.array(self.periods)
        return {
            "mean": float(periods.mean()),
            "std": float(periods.std()),
            "worst": float(np.abs(periods - self.period).max()),
            "periods": len(periods),
        }
