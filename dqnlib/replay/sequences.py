"""Episodes cut into fixed-length sequences for recurrent learning (R2D2's layout).

An episode's steps are trained in windows of ``length`` steps starting every ``length -
overlap`` steps (0, stride, 2 stride, ...). Each window is stored with up to ``burn_in``
steps before it (the burn-in: unrolled only to warm the recurrent state) and the actor's
state before the sequence's first step. A sequence is laid out left-aligned in ``burn_in +
length`` step slots::

    slot:   0 ... k-1 | k ... k+w-1 | k+w ...
            burn-in   | trained     | padding (mask False)
    obs:    one more slot than steps: obs[k+w] is the observation after the last step

k < burn_in only near the episode's start (there is less history), w < length only at its
end (a sequence never crosses an episode's end). The n-step target of each step is resolved
once, as the sequence is stored (``sequence_targets``): its lookahead stops at the
sequence's last step, bootstrapping from the observation after it unless the episode
terminated there (a truncated episode bootstraps from its final observation).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class SequenceLayout:
    """How episodes are cut: trained steps per sequence, steps shared by consecutive
    sequences, burn-in steps before each.

    Args:
        length: Trained steps per sequence (>= 1).
        overlap: Steps shared by consecutive sequences of an episode (0 <= overlap < length).
        burn_in: Steps before each sequence that only warm the state (>= 0).

    Raises:
        ValueError: If a value is out of range.
    """

    length: int
    overlap: int = 0
    burn_in: int = 0

    def __post_init__(self) -> None:
        if self.length < 1:
            raise ValueError(f"sequence length must be >= 1, got {self.length}")
        if not 0 <= self.overlap < self.length:
            raise ValueError(
                f"sequence overlap must be in [0, length {self.length}), got {self.overlap}"
            )
        if self.burn_in < 0:
            raise ValueError(f"sequence burn_in must be >= 0, got {self.burn_in}")

    @property
    def stride(self) -> int:
        """Steps between two sequences' starts."""
        return self.length - self.overlap

    @property
    def steps(self) -> int:
        """Step slots per stored sequence: ``burn_in + length``."""
        return self.burn_in + self.length


R2D2_LAYOUT = SequenceLayout(80, 40, 40)
"""R2D2's layout (Kapturowski et al. 2019): 80 trained steps, 40 shared, 40 of burn-in."""


def default_layout(
    max_episode_steps: int | None,
    length: int | None = None,
    overlap: int | None = None,
    burn_in: int | None = None,
) -> SequenceLayout:
    """The layout for an env: what is given, the rest derived from ``max_episode_steps``.

    Episodes of at most 80 steps: whole episodes (length ``max_episode_steps``, no overlap,
    no burn-in: every sequence starts at its episode's start, with the zero state). Longer or
    unbounded episodes: R2D2's 80/40/40. A given ``length`` caps the derived overlap and
    burn-in at half of it.

    Args:
        max_episode_steps: The env's step limit; None: unbounded.
        length: The trained steps per sequence; None: derived.
        overlap: The steps shared; None: derived.
        burn_in: The burn-in steps; None: derived.

    Returns:
        The layout.

    Raises:
        ValueError: If the result is out of range.
    """
    short = max_episode_steps is not None and max_episode_steps <= R2D2_LAYOUT.length
    base = SequenceLayout(max_episode_steps, 0, 0) if short else R2D2_LAYOUT
    size = base.length if length is None else length
    half = size // 2 if length is not None else size
    return SequenceLayout(
        size,
        min(base.overlap, half) if overlap is None else overlap,
        min(base.burn_in, half) if burn_in is None else burn_in,
    )


def sequence_targets(
    rewards: np.ndarray, terminal: bool, n_step: int, gamma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The n-step targets inside one sequence of ``R`` real steps.

    Step i sums m = min(n_step, R - i) rewards: reward_i = sum_u gamma^u r[i + u],
    discount_i = gamma^m (0 when ``terminal`` and the sum reaches the last step), and
    bootstraps from the observation at slot i + m.

    Args:
        rewards: The one-step rewards ``[R]``.
        terminal: Whether the last step terminated the episode.
        n_step: The most steps summed (>= 1).
        gamma: The discount factor.

    Returns:
        reward ``[R]`` float64, discount ``[R]`` float64, bootstrap slot ``[R]`` int64.
    """
    size = len(rewards)
    index = np.arange(size)
    steps = np.minimum(n_step, size - index)
    summed = np.zeros(size)
    for u in range(n_step):
        inside = index + u < size
        summed[inside] += gamma**u * rewards[index[inside] + u]
    ends_episode = terminal & (index + steps == size)
    discount = np.where(ends_episode, 0.0, gamma**steps)
    return summed, discount, index + steps


_KNOWN = {"obs", "action", "reward", "discount", "next_obs", "env_id", "episode_start", "state"}


class _Episode:
    """One env's running episode: the steps still needed by its next sequence."""

    def __init__(self) -> None:
        # obs, action, reward, state, and the step's flags (terminated and the collector's)
        self.steps: list[tuple[Any, Any, float, np.ndarray, dict[str, bool]]] = []
        self.offset = 0  # the episode step of steps[0]
        self.length = 0  # steps so far
        self.next_window = 0  # the episode step the next sequence's window starts at
        self.last_next_obs: Any = None


class SequenceCutter:
    """Cuts each env's stream of one-step transitions into sequences (see the module).

    ``add(transitions)`` takes what a collector hands a replay (n_step 1, with the actor's
    ``state`` before each step) and returns the sequences completed, each a dict of its
    slots; ``flags`` holds each step's bool columns (``terminated`` and the collector's
    flags), what a partition routes a sequence by. A sequence is complete when its window
    is full, when its episode terminates, or (truncated or cut) when the env's next
    transition starts a new episode.

    Args:
        layout: The sequence layout.
        n_step: The most rewards summed per target.
        gamma: The discount factor.
        num_envs: The number of envs whose streams arrive (grows as new env ids appear).
    """

    def __init__(
        self, layout: SequenceLayout, n_step: int, gamma: float, num_envs: int = 1
    ) -> None:
        self.layout, self.n_step, self.gamma = layout, int(n_step), float(gamma)
        self.episodes = [_Episode() for _ in range(num_envs)]

    def add(self, transitions: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
        """Take one-step transitions (env-major, in time order per env).

        Args:
            transitions: obs, action, reward, next_obs, terminated, env_id, episode_start and
                ``state`` (the recurrent state before each step).

        Returns:
            The sequences completed, in order.

        Raises:
            ValueError: If transitions come without ``state`` (the actor is not recurrent).
        """
        rows = len(transitions["reward"])
        if rows == 0:
            return []
        if "state" not in transitions:
            raise ValueError(
                "a sequence replay needs the recurrent state before each step ('state'): "
                "fill it from a collector whose actor has a recurrent network"
            )
        out: list[dict[str, Any]] = []
        obs, action = transitions["obs"], transitions["action"]
        reward, state = transitions["reward"], transitions["state"]
        next_obs, terminated = transitions["next_obs"], transitions["terminated"]
        starts, envs = transitions["episode_start"], transitions["env_id"]
        flags = {k: np.asarray(v) for k, v in transitions.items() if k not in _KNOWN}
        flags = {k: v for k, v in flags.items() if v.dtype == bool and v.shape == (rows,)}
        for i in range(rows):
            env = int(envs[i])
            while env >= len(self.episodes):
                self.episodes.append(_Episode())
            episode = self.episodes[env]
            if starts[i] and episode.length:
                out.extend(self._close(env, terminal=False))
                episode = self.episodes[env]
            marks = {name: bool(value[i]) for name, value in flags.items()}
            step = (obs[i].copy(), action[i].copy(), float(reward[i]), state[i], marks)
            episode.steps.append(step)
            episode.length += 1
            episode.last_next_obs = next_obs[i].copy()
            if terminated[i]:
                out.extend(self._close(env, terminal=True))
            elif episode.length == episode.next_window + self.layout.length:
                out.append(self._sequence(episode, episode.length, terminal=False))
                episode.next_window += self.layout.stride
                drop = max(0, episode.next_window - self.layout.burn_in) - episode.offset
                del episode.steps[:drop]
                episode.offset += drop
        return out

    def _close(self, env: int, terminal: bool) -> list[dict[str, Any]]:
        """The episode of ``env`` ended: its last sequence, if it has steps no sequence took."""
        episode = self.episodes[env]
        self.episodes[env] = _Episode()
        first = episode.next_window == 0
        if first or episode.length > episode.next_window + self.layout.overlap:
            return [self._sequence(episode, episode.length, terminal)]
        return []

    def _sequence(self, episode: _Episode, end: int, terminal: bool) -> dict[str, Any]:
        """The sequence whose window starts at ``episode.next_window`` and ends before
        ``end`` (with its burn-in prefix), in its slots."""
        start = max(0, episode.next_window - self.layout.burn_in)
        steps = episode.steps[start - episode.offset : end - episode.offset]
        rewards = np.array([step[2] for step in steps])
        reward, discount, bootstrap = sequence_targets(rewards, terminal, self.n_step, self.gamma)
        burn = episode.next_window - start
        return {
            "obs": [step[0] for step in steps] + [episode.last_next_obs],
            "action": [step[1] for step in steps],
            "reward": reward,
            "discount": discount,
            "bootstrap": bootstrap,
            "burn": burn,
            "state": steps[0][3],
            "flags": {
                name: np.array([step[4].get(name, False) for step in steps])
                for name in steps[-1][4]
            },
        }

    def state_dict(self) -> dict[str, Any]:
        """Every env's pending steps and counters (copies)."""
        return {
            "episodes": [
                {
                    "steps": list(e.steps),
                    "offset": e.offset,
                    "length": e.length,
                    "next_window": e.next_window,
                    "last_next_obs": e.last_next_obs,
                }
                for e in self.episodes
            ]
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.episodes = []
        for saved in state["episodes"]:
            episode = _Episode()
            episode.steps = [tuple(step) for step in saved["steps"]]
            episode.offset, episode.length = int(saved["offset"]), int(saved["length"])
            episode.next_window = int(saved["next_window"])
            episode.last_next_obs = saved["last_next_obs"]
            self.episodes.append(episode)
