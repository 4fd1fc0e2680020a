"""throughput.csv: env steps and updates per second of a distributed run, for the learner,
each actor and each shard, every few seconds."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

from dqnlib.distributed.sync import Progress

COLUMNS = (
    "seconds",
    "source",
    "env_steps",
    "env_steps_per_s",
    "updates",
    "updates_per_s",
    "transitions",
    "in_flight",
    "weight_lag_mean",
    "weight_lag_max",
)


class RunCounters(Protocol):
    """What the log reads of a run (``SyncRun`` and ``RayRun`` both have it)."""

    progress: Progress

    def shard_sizes(self) -> list[int]: ...

    def in_flight(self) -> list[int]: ...


class ThroughputLog:
    """Rows every ``every_s`` seconds (0: none): one for the learner (the whole run's env
    steps, updates, transitions held, blocks in flight, the mean weight lag of the blocks
    since the last row and the largest of the whole run), one per actor and one per shard.
    ``clock`` gives seconds.

    Args:
        every_s: Seconds between two rows; 0 (or less): no rows.
        clock: The time in seconds (rates are differences of it); default ``time.perf_counter``.
    """

    def __init__(self, every_s: float, clock: Callable[[], float] = time.perf_counter) -> None:
        self.every_s, self.clock = every_s, clock
        self._t0 = self._last = 0.0
        self._before: dict[str, Any] = {}

    def start(self, run: RunCounters) -> None:
        """Take the first snapshot (rates are measured from here).

        Args:
            run: The run whose counters are read (``SyncRun``, ``RayRun``).
        """
        self._t0 = self._last = self.clock()
        self._before = self._snapshot(run)

    @staticmethod
    def _snapshot(run: RunCounters) -> dict[str, Any]:
        p = run.progress
        return {
            "env_steps": p.env_steps,
            "updates": p.updates,
            "actor_steps": list(p.actor_steps),
            "blocks": sum(p.blocks),
            "lag_sum": p.weight_lag_sum,
        }

    def rows(self, run: RunCounters, final: bool = False) -> list[dict[str, Any]]:
        """The rows due now (``final``: due whatever the time, if any time has passed).

        Args:
            run: The run whose counters are read (the one given to ``start``).
            final: Whether the rows are due however short the time since the last (the run's
                end).

        Returns:
            The learner's row, one per actor and one per shard, each with every column of
                ``COLUMNS`` (None where the source has no value); [] when none is due.
        """
        now = self.clock()
        seconds = now - self._last
        if self.every_s <= 0 or seconds <= 0 or (seconds < self.every_s and not final):
            return []
        before, after = self._before, self._snapshot(run)
        self._last, self._before = now, after
        blank = dict.fromkeys(COLUMNS)
        elapsed = round(now - self._t0, 3)
        blocks = after["blocks"] - before["blocks"]
        sizes, in_flight = run.shard_sizes(), run.in_flight()
        rows = [
            {
                **blank,
                "seconds": elapsed,
                "source": "learner",
                "env_steps": after["env_steps"],
                "env_steps_per_s": (after["env_steps"] - before["env_steps"]) / seconds,
                "updates": after["updates"],
                "updates_per_s": (after["updates"] - before["updates"]) / seconds,
                "transitions": sum(sizes),
                "in_flight": sum(in_flight),
                "weight_lag_mean": (after["lag_sum"] - before["lag_sum"]) / blocks
                if blocks
                else None,
                "weight_lag_max": run.progress.weight_lag_max,
            }
        ]
        for i, steps in enumerate(after["actor_steps"]):
            rate = (steps - before["actor_steps"][i]) / seconds
            rows.append(
                {
                    **blank,
                    "seconds": elapsed,
                    "source": f"actor{i}",
                    "env_steps": steps,
                    "env_steps_per_s": rate,
                    "in_flight": in_flight[i],
                }
            )
        for j, size in enumerate(sizes):
            rows.append({**blank, "seconds": elapsed, "source": f"shard{j}", "transitions": size})
        return rows
