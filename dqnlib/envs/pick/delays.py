"""A delay line: what was pushed a fixed number of steps ago, for observation latency and
actuation delay."""

from __future__ import annotations

from collections import deque
from typing import Any


class DelayLine:
    """Holds the last ``steps + 1`` values pushed; ``push`` returns the oldest.

    Args:
        steps: how many steps a value waits before it comes out (0: at once).

    Raises:
        ValueError: ``steps`` is negative.
    """

    def __init__(self, steps: int) -> None:
        if steps < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        self.steps = steps
        self._values: deque = deque(maxlen=steps + 1)

    def restart(self, value: Any) -> Any:
        """Fill the line with ``value`` (an episode's start: nothing older exists) and return it.

        Args:
            value: the first value.

        Returns:
            ``value``.
        """
        self._values.clear()
        self._values.extend([value] * (self.steps + 1))
        return value

    def push(self, value: Any) -> Any:
        """Push ``value`` and return the value pushed ``steps`` pushes ago.

        Args:
            value: this step's value.

        Returns:
            The value ``steps`` steps old.
        """
        self._values.append(value)
        return self._values[0]
