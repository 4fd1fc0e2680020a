"""Action selection: greedy, epsilon-greedy, and fully random episodes."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from dqnlib.schedules import Schedule


def _check_q_shape(q_values: torch.Tensor) -> None:
    if q_values.dim() not in (2, 3):
        raise ValueError(
            "q_values must have shape [n_envs, n_actions] (or [n_envs, branches, n_actions] "
            f"for MultiDiscrete actions), got {tuple(q_values.shape)}"
        )


def greedy(q_values: torch.Tensor) -> np.ndarray:
    """argmax over the last dim, as an int64 numpy array: [n_envs], or [n_envs, branches]
    for branching Q-values ``[n_envs, branches, n_actions]``.

    Args:
        q_values: Q-values ``[n_envs, n_actions]`` or ``[n_envs, branches, n_actions]``.

    Returns:
        The argmax actions.

    Raises:
        ValueError: If ``q_values`` is not 2- or 3-dimensional.
    """
    _check_q_shape(q_values)
    if q_values.is_cpu and q_values.dtype != torch.bfloat16:  # numpy's argmax: less overhead
        values = q_values.detach() if q_values.requires_grad else q_values
        return values.numpy().argmax(axis=-1)
    return q_values.argmax(dim=-1).cpu().numpy()


def random_actions(
    uniform: np.ndarray, n_actions: int, mask: np.ndarray | None = None
) -> np.ndarray:
    """Uniform random actions from uniform draws in [0, 1) (one per env, or per env and
    branch): among all ``n_actions``, or among the allowed actions of ``mask`` (the draws'
    shape + [n_actions] bool; a row with none allowed draws among all).

    Args:
        uniform: Draws in [0, 1), one per action to pick (``[n_envs]`` or ``[n_envs, branches]``).
        n_actions: The number of actions (per branch).
        mask: ``uniform``'s shape + ``[n_actions]`` bool, True = allowed; None: all allowed.

    Returns:
        int64 actions, ``uniform``'s shape.
    """
    if mask is None:
        return np.minimum((uniform * n_actions).astype(np.int64), n_actions - 1)
    mask = mask | ~mask.any(axis=-1, keepdims=True)
    allowed = mask.sum(axis=-1)
    pick = np.minimum((uniform * allowed).astype(np.int64), allowed - 1)
    return (np.cumsum(mask, axis=-1) > pick[..., None]).argmax(axis=-1)


def masked_greedy(q_values: torch.Tensor, mask: np.ndarray | None) -> np.ndarray:
    """``greedy`` among each row's allowed actions (a row with none allowed: among all).

    Args:
        q_values: Q-values ``[n_envs, n_actions]`` or ``[n_envs, branches, n_actions]``.
        mask: Same shape bool, True = allowed; None: all allowed.

    Returns:
        The argmax actions among the allowed ones, int64 numpy array.
    """
    if mask is None:
        return greedy(q_values)
    if q_values.is_cpu and q_values.dtype != torch.bfloat16:
        _check_q_shape(q_values)
        mask = np.asarray(mask, dtype=bool)
        allowed = mask | ~mask.any(axis=-1, keepdims=True)
        return np.where(allowed, q_values.detach().numpy(), -np.inf).argmax(axis=-1)
    allowed = torch.as_tensor(mask, device=q_values.device)
    allowed = allowed | ~allowed.any(dim=-1, keepdim=True)
    return greedy(q_values.masked_fill(~allowed, float("-inf")))


def epsilon_greedy(
    q_values: torch.Tensor | Callable[[], torch.Tensor],
    epsilon: float | np.ndarray,
    rng: np.random.Generator,
    shape: tuple[int, int] | None = None,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Per env: a uniform random action with probability epsilon, else the greedy one.

    `epsilon` is a float or a per-env array [n_envs]. Draws one array rng.random((2, n_envs))
    per call (explore coin, random action), so the rng advances the same way for any epsilon.
    `q_values` may also be a function returning them, with `shape` = (n_envs, n_actions): it is
    called only when some env acts greedily, so an all-random step skips the network. The
    actions and the draws are the same either way. `mask` ([n_envs, n_actions] bool, True =
    allowed): random and greedy actions are both among the allowed ones.

    Branching Q-values (`shape` = (n_envs, branches, n_actions), MultiDiscrete actions): one
    coin per env (the whole action is random or greedy), then one draw per env and branch
    (rng.random(n_envs), then rng.random((n_envs, branches))); `mask` is then [n_envs,
    branches, n_actions] (a branch's real sub-actions).

    Args:
        q_values: Q-values ``[n_envs, n_actions]`` (or branching), or a function returning them.
        epsilon: The probability of a random action, in [0, 1]: one float or one per env
            ``[n_envs]``.
        rng: The generator the explore coins and random actions are drawn from.
        shape: The Q-values' shape; needed only when ``q_values`` is a function.
        mask: Allowed actions, bool of the Q-values' shape (True = allowed); None: all allowed.

    Returns:
        int64 actions, ``[n_envs]`` (``[n_envs, branches]`` for branching Q-values).

    Raises:
        ValueError: If ``epsilon`` is outside [0, 1], ``shape`` is missing for a function, or
            ``q_values`` has the wrong shape.
    """
    if isinstance(epsilon, (float, int)) or np.ndim(epsilon) == 0:
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
    elif np.min(epsilon) < 0.0 or np.max(epsilon) > 1.0:
        raise ValueError(f"epsilon must be in [0, 1], got {epsilon!r}")
    if callable(q_values):
        if shape is None:
            raise ValueError(
                "epsilon_greedy: give shape=(n_envs, n_actions) with a q_values function"
            )
    else:
        _check_q_shape(q_values)
        shape = tuple(q_values.shape)
    n_envs, n_actions = shape[0], shape[-1]
    if len(shape) == 3:
        coin, uniform = rng.random(n_envs), rng.random(shape[:2])
        explore = (coin < epsilon)[:, None]
    elif n_envs == 1 and type(epsilon) is float:  # one env (deployment, evaluation): no arrays
        coin, draw = rng.random(2).tolist()  # the same draws as rng.random((2, 1))
        if coin >= epsilon:
            return masked_greedy(q_values() if callable(q_values) else q_values, mask)
        if mask is None:  # random_actions' arithmetic on the one draw, in Python
            return np.array([min(int(draw * n_actions), n_actions - 1)], dtype=np.int64)
        return random_actions(np.array([draw]), n_actions, mask)
    else:
        coin, uniform = rng.random((2, n_envs))
        explore = coin < epsilon
    # Each numpy call on a few envs costs microseconds: skip the part no env uses (one count,
    # a quarter of what any() and all() cost on a one-env array).
    explorers = np.count_nonzero(explore)
    if explorers == 0:
        return masked_greedy(q_values() if callable(q_values) else q_values, mask)
    randoms = random_actions(uniform, n_actions, mask)
    if explorers == explore.size:
        return randoms
    values = q_values() if callable(q_values) else q_values
    return np.where(explore, randoms, masked_greedy(values, mask))


class QValues:
    """Q-values of a batch of observations, computed only when first asked for.

    ``shape`` is known up front ((n_envs, n_actions), or (n_envs, branches, n_actions) for
    MultiDiscrete actions), so an exploration that acts at random everywhere never runs
    the network. ``QValues.of(tensor)`` wraps values already computed. ``mask`` (None, or
    [n_envs, n_actions] bool, True = allowed) is the observations' legal actions: an
    exploration picks among them (``epsilon_greedy(..., mask=q_values.mask)``).

    Args:
        compute: A function returning the Q-values tensor (called at most once).
        n_envs: The batch size.
        n_actions: Actions (per branch).
        mask: ``[n_envs, n_actions]`` bool of allowed actions; None: all allowed.
        branches: The number of branches for MultiDiscrete actions; None: a single Discrete action.
    """

    def __init__(
        self,
        compute: Callable[[], torch.Tensor],
        n_envs: int,
        n_actions: int,
        mask: np.ndarray | None = None,
        branches: int | None = None,
    ) -> None:
        self._compute = compute
        self._values: torch.Tensor | None = None
        self.shape = (n_envs, n_actions) if branches is None else (n_envs, branches, n_actions)
        self.mask = mask

    @classmethod
    def of(cls, values: torch.Tensor, mask: np.ndarray | None = None) -> QValues:
        """Wrap a computed ``[n_envs, n_actions]`` tensor.

        Args:
            values: The computed Q-values, ``[n_envs, n_actions]`` or ``[n_envs, branches,
                n_actions]``.
            mask: Allowed actions, as for the class; None: all allowed.

        Returns:
            A ``QValues`` holding ``values``.
        """
        _check_q_shape(values)
        branches = values.shape[1] if values.dim() == 3 else None
        handle = cls(lambda: values, values.shape[0], values.shape[-1], mask, branches)
        handle._values = values
        return handle

    def __call__(self) -> torch.Tensor:
        if self._values is None:
            self._values = self._compute()
        return self._values


@runtime_checkable
class Exploration(Protocol):
    """How an agent turns Q-values into actions while collecting.

    ``select`` returns int64 actions [n_envs]; envs where ``random_env_mask`` is True play a
    fully random episode. ``epsilon(step)`` is logged with each episode (0 for explorations
    without one). Random state goes in ``state_dict``.
    """

    def select(
        self, q_values: QValues, step: int, random_env_mask: np.ndarray | None = None
    ) -> np.ndarray:
        """Actions for a batch of envs from their (lazily computed) Q-values.

        Args:
            q_values: The Q-values, computed when first called (its ``shape`` and ``mask`` are known
                up front).
            step: The env step (for schedules).
            random_env_mask: ``[n_envs]`` bool, True for envs acting fully at random; None: none.

        Returns:
            int64 actions ``[n_envs]`` (``[n_envs, branches]`` for MultiDiscrete actions).
        """
        ...

    def epsilon(self, step: int) -> float:
        """The exploration rate at ``step``, for the episode logs.

        Args:
            step: The env step.

        Returns:
            Epsilon (0 for an exploration without one).
        """
        ...

    def random_env_mask(self, episode_indices: np.ndarray) -> np.ndarray | None:
        """Which envs play a fully random episode.

        Args:
            episode_indices: Each env's 0-based episode index, ``[n_envs]``.

        Returns:
            ``[n_envs]`` bool, or None when none does.
        """
        ...

    def state_dict(self) -> dict[str, Any]:
        """The random state, for checkpoints."""
        ...

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` saved.

        Args:
            state: What ``state_dict()`` returned.
        """
        ...


@dataclass(frozen=True)
class RandomEpisodes:
    """Every `every`-th episode is fully random: 0-based indexes every-1, 2*every-1, ...

    Args:
        every: The period in episodes (an int >= 1; 1 makes every episode random).

    Raises:
        ValueError: If ``every`` is not an int >= 1.
    """

    every: int

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise ValueError(f"every must be an int >= 1, got {self.every!r}")

    def is_random(self, episode_index: int) -> bool:
        """Whether the episode with 0-based index ``episode_index`` is fully random.

        Args:
            episode_index: The episode's 0-based index.
        """
        return (episode_index + 1) % self.every == 0

    def mask(self, episode_indices: np.ndarray) -> np.ndarray:
        """Vectorised is_random over per-env episode indexes -> bool array.

        Args:
            episode_indices: Each env's 0-based episode index.

        Returns:
            A bool array, True where the episode is random.
        """
        return (np.asarray(episode_indices) + 1) % self.every == 0


class EpsilonGreedy:
    """epsilon-greedy with epsilon = schedule(step); owns its rng (saved in state_dict).

    Args:
        schedule: Epsilon as a function of the env step (a ``Schedule``).
        seed: A seed or a generator for the rng; None: fresh entropy.
        random_episodes: Which episodes are fully random; None: none.

    Raises:
        TypeError: If ``schedule`` is not callable.
    """

    def __init__(
        self,
        schedule: Schedule,
        seed: int | np.random.Generator | None = None,
        random_episodes: RandomEpisodes | None = None,
    ) -> None:
        if not callable(schedule):
            raise TypeError(f"schedule must be callable as schedule(step), got {schedule!r}")
        self.schedule = schedule
        self.random_episodes = random_episodes
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    def epsilon(self, step: int) -> float:
        """``schedule(step)``.

        Args:
            step: The env step.
        """
        return float(self.schedule(step))

    def random_env_mask(self, episode_indices: np.ndarray) -> np.ndarray | None:
        """Which envs play a fully random episode, given each env's 0-based episode index.

        Args:
            episode_indices: Each env's 0-based episode index, ``[n_envs]``.

        Returns:
            ``[n_envs]`` bool, or None without ``random_episodes``.
        """
        if self.random_episodes is None:
            return None
        return self.random_episodes.mask(episode_indices)

    def select(
        self, q_values: QValues, step: int, random_env_mask: np.ndarray | None = None
    ) -> np.ndarray:
        """Actions [n_envs]; envs where random_env_mask is True act uniformly at random.

        The network behind ``q_values`` runs only when some env acts greedily.

        Args:
            q_values: The Q-values (``QValues``; its ``mask`` limits the choice).
            step: The env step, for the schedule.
            random_env_mask: ``[n_envs]`` bool, True for envs acting fully at random; None: none.
        """
        epsilon: float | np.ndarray = self.epsilon(step)
        if random_env_mask is not None:
            epsilon = np.where(random_env_mask, 1.0, epsilon)
        mask = getattr(q_values, "mask", None)
        return epsilon_greedy(q_values, epsilon, self.rng, q_values.shape, mask)

    def state_dict(self) -> dict[str, Any]:
        """The rng's state."""
        return {"rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore the rng's state.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.rng.bit_generator.state = state["rng"]
