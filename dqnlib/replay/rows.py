"""Single-env n-step transitions as rows: the accumulator's fast path, read as a mapping."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.nstep import TRANSITION_KEYS, NStepAccumulator, Row

_ONE = (1,)
_BOOL = np.dtype(bool)

_COLUMNS = tuple(key for key in TRANSITION_KEYS if key != "key")  # the dict's, a key aside


class Rows(Mapping[str, np.ndarray]):
    """Completed transitions of one env, kept as rows; as a mapping, the n-step
    accumulator's dict (``obs``, ``action``, ``reward``, ``discount``, ``next_obs``,
    ``terminated``, ``env_id``, ``episode_start``), each column stacked when first read.

    A sink that can write rows one at a time (``ReplayBuffer`` over a single-row storage)
    reads ``rows``; any other reads the columns. The rows' obs and action may be views of the
    accumulator's pending windows: read them before the accumulator's next push.

    Args:
        rows: The transitions, oldest first.
        observation_shape: The shape of one observation (for stacking no rows).
        observation_dtype: The observations' dtype.
        action_shape: The shape of one action.
        action_dtype: The actions' dtype.
    """

    __slots__ = ("_columns", "_shapes", "rows")

    def __init__(
        self,
        rows: Sequence[Row],
        observation_shape: tuple[int, ...],
        observation_dtype: np.dtype,
        action_shape: tuple[int, ...],
        action_dtype: np.dtype,
    ) -> None:
        self.rows = rows
        self._shapes = (observation_shape, observation_dtype, action_shape, action_dtype)
        self._columns: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return len(_COLUMNS)

    def __iter__(self) -> Iterator[str]:
        return iter(_COLUMNS)

    def __getitem__(self, name: str) -> np.ndarray:
        column = self._columns.get(name)
        if column is None:
            column = self._columns[name] = self._column(name)
        return column

    def _column(self, name: str) -> np.ndarray:
        rows, count = self.rows, len(self.rows)
        obs_shape, obs_dtype, action_shape, action_dtype = self._shapes
        if name in ("obs", "next_obs", "action"):
            at = {"obs": 0, "action": 1, "next_obs": 4}[name]
            shape, dtype = (
                (action_shape, action_dtype) if name == "action" else (obs_shape, obs_dtype)
            )
            out = np.empty((count, *shape), dtype=dtype)
            for i, row in enumerate(rows):
                out[i] = row[at]
            return out
        if name == "env_id":
            return np.zeros(count, dtype=np.int64)
        if name not in _COLUMNS:
            raise KeyError(name)
        at = {"reward": 2, "discount": 3, "terminated": 5, "episode_start": 6}[name]
        dtype = np.float64 if at < 5 else bool
        return np.array([row[at] for row in rows], dtype=dtype).reshape(count)


def plain_rows(
    accumulator: NStepAccumulator,
    step: tuple[Any, Any, Any, Any, Any, Any],
    obs_batch_shape: tuple[int, ...],
    obs_dtype: np.dtype,
    action_batch_shape: tuple[int, ...],
    action_dtype: np.dtype,
) -> Rows | None:
    """Push one single-env vector step ``(obs, action, reward, next_obs, terminated,
    truncated)`` through ``accumulator.add_plain``; the completed transitions as ``Rows``.

    Returns None, having done nothing, unless the accumulator is ``plain_single`` and every
    input is a numpy array of exactly the expected shape and dtype (obs and next_obs of
    ``obs_dtype``, action of ``action_dtype``, bool terminated and truncated) with a finite
    float reward: the general ``add`` then converts, or raises its errors.

    Args:
        accumulator: The single-env accumulator.
        step: ``(obs, action, reward, next_obs, terminated, truncated)``, each with leading dim 1.
        obs_batch_shape: The expected shape of obs and next_obs, ``(1, *observation_shape)``.
        obs_dtype: Their expected dtype.
        action_batch_shape: The expected action shape, ``(1, *action_shape)``.
        action_dtype: Its expected dtype.

    Returns:
        The completed transitions (maybe none), or None when the fast path does not apply.
    """
    obs, action, reward, next_obs, terminated, truncated = step
    if not accumulator.plain_single:
        return None
    try:
        if not (
            obs.shape == obs_batch_shape
            and next_obs.shape == obs_batch_shape
            and obs.dtype is obs_dtype
            and next_obs.dtype is obs_dtype
            and action.shape == action_batch_shape
            and action.dtype is action_dtype
            and reward.shape == _ONE
            and terminated.shape == _ONE
            and truncated.shape == _ONE
            and terminated.dtype is _BOOL
            and truncated.dtype is _BOOL
        ):
            return None
    except AttributeError:  # not arrays: the general path converts them
        return None
    r = reward.item()
    if type(r) is not float or not math.isfinite(r):
        return None
    rows = accumulator.add_plain(
        obs[0], action[0], r, next_obs[0], terminated.item(), truncated.item()
    )
    return Rows(rows, obs_batch_shape[1:], obs_dtype, action_batch_shape[1:], action_dtype)
