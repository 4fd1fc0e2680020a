"""A run's counters (``TrainState``) and the layout of a trainer's checkpoint state."""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

STATE_VERSION = "0.3.0"
"""The state layout this version writes into checkpoints (0.1.0 wrote none)."""

READABLE = ("0.2.0", STATE_VERSION)
"""The layouts this version reads (0.2.0's is rewritten into this one's)."""

SOURCE_FAILED = "every actor of the distributed run died"
"""How the stop reason of a run whose source could not go on begins."""


@dataclass
class TrainState:
    """Counters of a run; callbacks may set ``stop`` or clear ``learning``.

    Args:
        step: Env transitions collected.
        episodes: Training episodes finished.
        learning: Whether gradient updates run.
        stop: Whether the loop ends after the current step.
        train_seconds: Wall-clock seconds in the loop, evaluation excluded.
        eval_seconds: Wall-clock seconds evaluating.
        dropped: Transitions dropped as non-finite.
        max_abs_reward: The largest |reward| seen so far.
        stop_reason: Why a callback stopped the run, or None.
    """

    step: int = 0
    """Env transitions collected (summed over parallel envs)."""
    episodes: int = 0
    """Training episodes finished."""
    learning: bool = True
    """Whether gradient updates run."""
    stop: bool = False
    """Set to end the loop after the current step."""
    train_seconds: float = 0.0
    """Wall-clock seconds spent in the loop, evaluation excluded."""
    eval_seconds: float = 0.0
    """Wall-clock seconds spent evaluating."""
    dropped: int = 0
    """Transitions dropped for a non-finite reward or observation."""
    max_abs_reward: float = 0.0
    """Largest |reward| seen so far (the divergence guard keeps its own robust scale,
    ``RewardScale``)."""
    stop_reason: str | None = None
    """Why a callback stopped the run early (e.g. divergence), if it says."""

    @property
    def diverged(self) -> bool:
        """Whether the divergence guard stopped the run (its healthy networks restored)."""
        return (self.stop_reason or "").startswith("divergence")

    @property
    def source_failed(self) -> bool:
        """Whether the run stopped because its source could not go on (every actor of a
        distributed run died)."""
        return (self.stop_reason or "").startswith(SOURCE_FAILED)


def current_layout(saved: Mapping[str, Any]) -> dict[str, Any]:
    """A trainer's saved state in this version's layout (0.2.0's rewritten, not changed).

    0.2.0 kept the replay schedule's next update step in the counters and a single-process
    run's collector, or a distributed run's learner, shards, actors and progress, at the top.

    Args:
        saved: What a trainer's ``state_dict()`` returned, in any layout of ``READABLE``.

    Returns:
        The state in the layout ``STATE_VERSION`` names.

    Raises:
        ValueError: If the layout is not one this version reads.
    """
    version = saved.get("version")
    if version not in READABLE:
        raise ValueError(
            f"the checkpoint was written by dqnlib {version or '0.1.0'}, whose checkpoint "
            f"layout this version ({STATE_VERSION}) does not read: finish that run with "
            f"the version that wrote it, or start a new run"
        )
    if version == STATE_VERSION:
        return dict(saved)
    state = copy.copy(dict(saved))
    counters = dict(state["state"])
    schedule = {"next_update_step": counters.pop("next_update_step")}
    state["state"] = counters
    if state.get("distributed"):
        parts = ("learner", "shards", "actors", "progress")
        state["source"] = {key: state.pop(key) for key in parts}
        state["schedule"] = None
    else:
        state["source"] = state.pop("collector")
        state["schedule"] = schedule
        state["distributed"] = False
    state["version"] = STATE_VERSION
    return state
