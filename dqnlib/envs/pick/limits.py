"""The command layer's limits: how far one command may move the target, how fast and how
sharply the tool may move, and where the arm can reach with the tool pointing down.

A command is checked before any motion (``CommandGate.check``): its target is kept in the
workspace box, then within the arm's tool-down reach, then within ``max_displacement`` of the
current target; past a limit it is clipped, or refused with a one-line
``CommandRefusedError`` (``PickEnv.send`` under ``on_limit="refuse"``; the env's own actions
are always clipped). The tool then heads for the target along a path whose speed and
acceleration stay within their shares of ``tool_speed`` and ``tool_acceleration``
(``motion.ToolPath``), so that the tool following it keeps within the limits themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dqnlib.envs.pick.robot import RobotSpec

ON_LIMIT = ("clip", "refuse")


class CommandRefusedError(ValueError):
    """A command past a limit of the command layer (its message names the limit)."""


class UnreachableTargetError(CommandRefusedError):
    """A command whose target the arm cannot reach with the tool pointing down."""


@dataclass(frozen=True)
class MotionLimits:
    """Limits on the commands the arm follows (free motion; a contact may slow it further).

    Attributes:
        max_displacement: farthest one command may move the target from the current one (m).
        tool_speed: largest speed of the tool point (m/s).
        tool_acceleration: acceleration limit of the tool point (m/s^2).
        path_speed_share, path_acceleration_share: the shares of ``tool_speed`` and
            ``tool_acceleration`` the tool's commanded path keeps to. The tool lags its path
            and overshoots it while catching up, so a path at the limits themselves takes the
            tool past them; at these shares the tool itself stays within them on the far
            command of ``benchmarks.pick_limits`` (the acceleration to within 1.3x: the
            servos jerk at each period's change of speed), which measures it.
        max_turn: largest change of the tool's yaw one command may ask (rad): a command that
            turns the tool far at once takes the tool point past ``tool_speed`` while the wrist
            turns.
        reach_margin: how far inside the arm's full stretch a target must stay (m): a
            stretched arm is singular and its IK stops converging.
        on_limit: ``PickEnv.send`` "clip"s a command to the limits or "refuse"s it
            (``CommandRefusedError``); actions are always clipped.
    """

    max_displacement: float = 0.05
    tool_speed: float = 0.5
    tool_acceleration: float = 10.0
    path_speed_share: float = 0.8
    path_acceleration_share: float = 0.7
    max_turn: float = math.radians(7.5)
    reach_margin: float = 0.01
    on_limit: str = "clip"

    def __post_init__(self) -> None:
        for name in ("max_displacement", "tool_speed", "tool_acceleration", "max_turn"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("path_speed_share", "path_acceleration_share"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {getattr(self, name)}")
        if not self.reach_margin >= 0:
            raise ValueError(f"reach_margin must be >= 0, got {self.reach_margin}")
        if self.on_limit not in ON_LIMIT:
            raise ValueError(f"on_limit must be one of {ON_LIMIT}, got {self.on_limit!r}")


class ToolDownReach:
    """Where the arm reaches with the tool pointing down: the wrist's pitch joint, a fixed
    height above the tool point, within the upper arm and forearm's stretch of the shoulder.

    Args:
        robot: the arm's dimensions.
        margin: how far inside the full stretch to stay (m).
    """

    def __init__(self, robot: RobotSpec, margin: float) -> None:
        self._shoulder = robot.base_height
        self._wrist_above_tool = robot.wrist + robot.tool_offset
        self._stretch = robot.upper_arm + robot.forearm - margin

    def radius(self, z: float) -> float:
        """The largest horizontal distance from the base's axis of a reachable tool point at
        height ``z`` (m; 0 where none is)."""
        rise = z + self._wrist_above_tool - self._shoulder
        return math.sqrt(max(self._stretch**2 - rise**2, 0.0))

    def contains(self, point: np.ndarray) -> bool:
        """Whether the tool point ``point`` (x, y, z) is within reach."""
        return math.hypot(point[0], point[1]) <= self.radius(point[2]) + 1e-12

    def clip(self, point: np.ndarray) -> np.ndarray:
        """``point`` moved horizontally towards the base's axis until within reach."""
        radius, outer = math.hypot(point[0], point[1]), self.radius(point[2])
        if radius <= outer:
            return point
        return np.array([point[0] * outer / radius, point[1] * outer / radius, point[2]])


class CommandGate:
    """Checks each command's target against the box, the reach and the displacement limit.

    Args:
        limits: the command layer's limits.
        reach: the arm's tool-down reach.
        low, high: (x, y, z) bounds of the workspace box (m).
    """

    def __init__(
        self, limits: MotionLimits, reach: ToolDownReach, low: np.ndarray, high: np.ndarray
    ) -> None:
        self.limits = limits
        self.reach = reach
        self._low, self._high = low, high

    def check(self, target: np.ndarray, current: np.ndarray, *, refuse: bool) -> np.ndarray:
        """The target to follow for a command asking for ``target`` from ``current``.

        Args:
            target: the command's (x, y, z) target (m).
            current: the target the arm follows now (m).
            refuse: refuse a command past the reach or the displacement limit (else clip it).

        Returns:
            ``target`` within the box (always clipped), the reach and ``max_displacement``.

        Raises:
            UnreachableTargetError: out of reach, when refusing.
            CommandRefusedError: farther than ``max_displacement``, when refusing.
        """
        boxed = np.minimum(np.maximum(target, self._low), self._high)
        if not self.reach.contains(boxed):
            if refuse:
                where = ", ".join(f"{v:.3f}" for v in boxed)
                raise UnreachableTargetError(f"target ({where}) m is out of tool-down reach")
            boxed = self.reach.clip(boxed)
        move = boxed - current
        distance = float(np.linalg.norm(move))
        limit = self.limits.max_displacement
        if distance <= limit:
            return boxed
        if refuse:
            raise CommandRefusedError(
                f"command moves the target {distance:.3f} m, above max_displacement {limit} m"
            )
        return current + move * (limit / distance)

    def check_turn(self, yaw: float, current: float, *, refuse: bool) -> float:
        """The yaw to follow for a command asking for ``yaw`` from ``current`` (rad): at most
        ``max_turn`` from it (clipped, or refused when ``refuse``)."""
        turn, most = yaw - current, self.limits.max_turn
        if abs(turn) <= most:
            return yaw
        if refuse:
            raise CommandRefusedError(
                f"command turns the tool {abs(turn):.3f} rad, above max_turn {most:.3f} rad"
            )
        return current + math.copysign(most, turn)
