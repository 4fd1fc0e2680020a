"""The task part: the thesis' picking reward, stuck detection, start modes and termination.

Reward per step (the thesis' shaping, after its reference [13]):

- not lifted: ``approach_scale * exp(-distance / approach_length)``, a small reward growing
  exponentially as the tool point nears the object's centre;
- lifted (both finger pads touch the object and the object does not touch the table):
  ``lift_scale * (1 + height / target_height)``, larger and growing with the object's height;
- success: once lifted with ``height > target_height``, ``+success_bonus`` and the episode ends;
- stuck: ``-stuck_penalty`` added whenever the gripper presses on the table (the normal force of
  its contacts with the table above ``floor_force``), presses the object into the table (its
  downward push on an object resting on the table above ``object_press_force``) or the tool
  point is blocked more than ``block_distance`` from its target.

``height`` is how far the object's centre has risen above its resting height on the table.
Every term is multiplied by ``reward_scale`` (0.01 by default: the +1000 bonus becomes +10).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

START_MODES = ("far", "above", "in_grasp")


@dataclass(frozen=True)
class PickState:
    """What the task needs to know after a step (all positions in the world frame, metres)."""

    tool: np.ndarray
    target: np.ndarray
    object_position: np.ndarray
    object_height: float
    left_contact: bool
    right_contact: bool
    object_on_table: bool
    floor_force: float
    object_press_force: float = 0.0


@dataclass(frozen=True)
class RewardTerms:
    """One step's reward split into its terms, with the flags that chose them."""

    approach: float
    lift: float
    success: float
    stuck: float
    lifted: bool
    is_success: bool
    is_stuck: bool

    @property
    def total(self) -> float:
        """The step's reward."""
        return self.approach + self.lift + self.success + self.stuck


@dataclass(frozen=True)
class TaskSpec:
    """Reward weights, thresholds and start modes of the picking task.

    Attributes:
        approach_scale, approach_length: approach reward ``scale * exp(-d / length)``.
        lift_scale: lifted reward ``scale * (1 + height / target_height)``.
        success_bonus: reward when the lifted object passes ``target_height`` (the episode ends).
        target_height: rise of the object's centre that counts as picked (m).
        stuck_penalty: subtracted on each step the arm is stuck.
        floor_force: gripper-on-table normal force that counts as pressing into the floor (N).
        object_press_force: downward push of the gripper on an object resting on the table
            that counts as pressing it into the table (N). Above what closing on an object
            can wedge down (a pad meeting a lying cylinder above its axis: up to 25 N under a
            40 N squeeze), below what the arm pushes with (over 200 N).
        block_distance: tool-to-target distance that counts as blocked (m); the tool normally
            lags its target by about 5 mm.
        start_weights: relative probability of each start mode (``far``: home pose;
            ``above``: tool 10 cm above the object; ``in_grasp``: object between open fingers).
        home: tool point of the ``far`` start (m).
        above_height: tool height above the object's centre in the ``above`` start (m).
        reward_scale: every term is multiplied by this. The default 0.01 turns the thesis'
            +1000 bonus into +10 (and the approach reward into at most 0.01 per step) without
            changing which policy is best: Dueling DDQN with the Huber loss learned the above
            and in-grasp starts within 75k steps at 0.01 and not at all at 1.0
            (benchmarks/picking.py). Set 1.0 for the thesis' raw magnitudes.
    """

    approach_scale: float = 1.0
    approach_length: float = 0.05
    lift_scale: float = 2.0
    success_bonus: float = 1000.0
    target_height: float = 0.10
    stuck_penalty: float = 5.0
    floor_force: float = 5.0
    object_press_force: float = 40.0
    block_distance: float = 0.03
    start_weights: Mapping[str, float] | None = None
    home: tuple[float, float, float] = (0.30, 0.0, 0.30)
    above_height: float = 0.10
    reward_scale: float = 0.01

    def __post_init__(self) -> None:
        for name in (
            "approach_length",
            "target_height",
            "floor_force",
            "object_press_force",
            "block_distance",
            "reward_scale",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("approach_scale", "lift_scale", "success_bonus", "stuck_penalty"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        weights = self.weights()
        if any(w < 0 for w in weights.values()) or sum(weights.values()) <= 0:
            raise ValueError(f"start_weights must be >= 0 with a positive sum, got {weights}")

    def weights(self) -> dict[str, float]:
        """Start-mode weights, every mode present (equal weights by default)."""
        if self.start_weights is None:
            return dict.fromkeys(START_MODES, 1.0)
        unknown = set(self.start_weights) - set(START_MODES)
        if unknown:
            raise ValueError(
                f"start_weights has unknown modes {sorted(unknown)}; use {START_MODES}"
            )
        return {mode: float(self.start_weights.get(mode, 0.0)) for mode in START_MODES}


class PickTask:
    """Evaluates the reward and picks start modes; holds no state of its own."""

    def __init__(self, spec: TaskSpec | None = None) -> None:
        self.spec = spec or TaskSpec()
        weights = self.spec.weights()
        total = sum(weights.values())
        self._modes = list(weights)
        self._probs = np.array([weights[m] / total for m in self._modes])

    def sample_start_mode(self, rng: np.random.Generator) -> str:
        """Draw a start mode by the configured weights."""
        return self._modes[int(rng.choice(len(self._modes), p=self._probs))]

    def start_tool_position(self, mode: str, object_position: np.ndarray) -> np.ndarray:
        """Where the tool point starts in ``mode`` for an object resting at ``object_position``."""
        if mode == "far":
            return np.array(self.spec.home, dtype=float)
        if mode == "above":
            return np.asarray(object_position, float) + np.array((0.0, 0.0, self.spec.above_height))
        if mode == "in_grasp":
            return np.asarray(object_position, float).copy()
        raise ValueError(f"mode must be one of {START_MODES}, got {mode!r}")

    def is_lifted(self, state: PickState) -> bool:
        """Both pads touch the object and the object is off the table."""
        return state.left_contact and state.right_contact and not state.object_on_table

    def is_stuck(self, state: PickState) -> bool:
        """The gripper presses on the table, directly or through the object, or the tool is
        blocked far from its target."""
        blocked = math.dist(state.target, state.tool) > self.spec.block_distance
        pressing = state.floor_force > self.spec.floor_force
        return pressing or state.object_press_force > self.spec.object_press_force or blocked

    def evaluate(self, state: PickState) -> RewardTerms:
        """Return the step's reward terms for the state after the step."""
        s = self.spec
        lifted = self.is_lifted(state)
        stuck = self.is_stuck(state)
        success = lifted and state.object_height > s.target_height
        if lifted:
            approach = 0.0
            lift = s.lift_scale * (1.0 + max(state.object_height, 0.0) / s.target_height)
        else:
            distance = math.dist(state.object_position, state.tool)
            approach = s.approach_scale * math.exp(-distance / s.approach_length)
            lift = 0.0
        k = s.reward_scale
        return RewardTerms(
            approach=k * approach,
            lift=k * lift,
            success=k * s.success_bonus if success else 0.0,
            stuck=-k * s.stuck_penalty if stuck else 0.0,
            lifted=lifted,
            is_success=success,
            is_stuck=stuck,
        )
