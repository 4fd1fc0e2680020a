"""Minari datasets in: a local dataset by id or path, its spaces checked, its episodes as
arrays, and the n-step transitions they give handed to a replay's one door.

A dataset is read with ``minari`` (HDF5 through h5py, metadata as JSON): nothing in it is
imported or run. Its environment is named by the id in its metadata only (the entry point
stored beside it is never imported); ``MINARI_DATASETS_PATH`` is where ids are looked up,
as Minari does, and nothing is downloaded.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dqnlib.replay.inlet import NStepInlet
from dqnlib.replay.protocol import TransitionSink
from dqnlib.spaces import ObservationLayout, SpaceError, observation_layout

PROVENANCE_KEY = "dqnlib"
"""The metadata.json key under which ``dqnlib dataset`` writes a recording's provenance."""


class DatasetError(ValueError):
    """A dataset that cannot be found or used (the message names the dataset and why)."""


@dataclass
class Episode:
    """One episode's arrays: ``observations`` ``[T + 1, ...]`` encoded as replay stores them
    (``ObservationLayout.encode``), ``actions`` ``[T]`` (``[T, D]`` for MultiDiscrete) as
    indices from 0, and ``rewards``, ``terminations``, ``truncations`` ``[T]``.

    Args:
        observations: The T + 1 observations, encoded.
        actions: The T actions (indices from 0).
        rewards: The T rewards.
        terminations: Whether each step ended the episode in a terminal state.
        truncations: Whether each step ended it by a time limit (or any cut).
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray

    def __len__(self) -> int:
        return len(self.rewards)


@dataclass
class OfflineDataset:
    """A loaded dataset: where it is, its spaces, its episodes and its metadata.

    Args:
        name: The id or path it was loaded by.
        path: Its ``data`` directory (metadata.json and the HDF5 file).
        env_id: The environment id in its metadata; None when it names none.
        observation_space: The observations' space.
        action_space: The actions' space (Discrete or MultiDiscrete).
        episodes: Its episodes, in order.
        metadata: metadata.json as read (JSON values only).
    """

    name: str
    path: Path
    env_id: str | None
    observation_space: gym.Space
    action_space: gym.Space
    episodes: list[Episode]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def transitions(self) -> int:
        """The number of steps (one-step transitions) in all episodes."""
        return sum(len(e) for e in self.episodes)

    @property
    def provenance(self) -> dict[str, Any]:
        """What ``dqnlib dataset`` recorded about the recording (empty for another dataset)."""
        found = self.metadata.get(PROVENANCE_KEY, {})
        return found if isinstance(found, dict) else {}

    @property
    def reference_scores(self) -> tuple[float, float] | None:
        """Minari's ``ref_min_score`` and ``ref_max_score`` from the metadata (None when it
        gives neither); ``load_dataset`` has checked them."""
        low, high = self.metadata.get("ref_min_score"), self.metadata.get("ref_max_score")
        return None if low is None and high is None else (float(low), float(high))

    def normalized(self, score: float) -> float:
        """``score`` normalised as Minari does: ``(score - ref_min) / (ref_max - ref_min)``
        (0 the reference minimum, 1 the maximum).

        Args:
            score: A return.

        Returns:
            The normalised score.

        Raises:
            ValueError: If the dataset gives no reference scores.
        """
        if self.reference_scores is None:
            raise ValueError(f"dataset {self.name!r} gives no reference scores")
        low, high = self.reference_scores
        return (float(score) - low) / (high - low)

    def returns(self) -> np.ndarray:
        """Every episode's undiscounted return."""
        return np.array([float(e.rewards.sum()) for e in self.episodes])


def datasets_root() -> Path:
    """Where dataset ids are looked up: ``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    root = os.environ.get("MINARI_DATASETS_PATH")
    return Path(root) if root else Path.home() / ".minari" / "datasets"


def dataset_path(name: str) -> Path:
    """The ``data`` directory of a dataset given by path (the dataset's directory or its
    ``data`` directory) or by id under ``datasets_root()``.

    Args:
        name: A path, or an id such as ``cartpole/weak-v0``.

    Returns:
        The directory holding its metadata.json.

    Raises:
        DatasetError: If no such dataset is there.
    """
    for candidate in (Path(name), datasets_root() / name):
        for data in (candidate / "data", candidate):
            if (data / "metadata.json").is_file():
                return data
    raise DatasetError(
        f"dataset {name!r} not found: no directory {name} with a metadata.json, nor "
        f"{datasets_root() / name} (ids are looked up in MINARI_DATASETS_PATH; nothing downloads)"
    )


def read_metadata(name: str) -> dict[str, Any]:
    """A dataset's metadata.json (JSON only: nothing else is read).

    Args:
        name: A path, or an id under ``MINARI_DATASETS_PATH``.

    Returns:
        The metadata.

    Raises:
        DatasetError: If the dataset is not found or its metadata is not a JSON object.
    """
    path = dataset_path(name) / "metadata.json"
    try:
        metadata = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DatasetError(f"dataset {name!r}: {path} cannot be read: {_short(err)}") from None
    if not isinstance(metadata, dict):
        raise DatasetError(f"dataset {name!r}: {path} is not a JSON object")
    return metadata


def env_id_of(metadata: dict[str, Any]) -> str | None:
    """The environment id a dataset's metadata names (its ``env_spec``'s id), or None.

    Args:
        metadata: What ``read_metadata`` returned.

    Returns:
        The id, or None when it names none.
    """
    spec = metadata.get("env_spec")
    try:
        found = json.loads(spec).get("id") if isinstance(spec, str) else None
    except (ValueError, AttributeError):
        return None
    return found if isinstance(found, str) and found else None


def load_dataset(name: str) -> OfflineDataset:
    """A local Minari dataset by id or path, every episode read and checked.

    Args:
        name: A path, or an id under ``MINARI_DATASETS_PATH``.

    Returns:
        The dataset.

    Raises:
        DatasetError: If it is not found, has actions dqnlib does not learn (continuous),
            observations it cannot store, missing or inconsistent fields, or no steps.
    """
    path = dataset_path(name)
    try:
        import minari
    except ImportError:
        raise DatasetError(
            "reading Minari datasets needs the offline extra: pip install 'dqnlib[offline]'"
        ) from None
    metadata = read_metadata(str(path))
    try:
        data = minari.MinariDataset(path)
        observation_space, action_space = data.observation_space, data.action_space
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise DatasetError(f"dataset {name!r} cannot be read: {_short(err)}") from None
    _check_actions(name, action_space)
    try:
        layout = observation_layout(observation_space)
    except SpaceError as err:
        raise DatasetError(f"dataset {name!r}: {err}") from None
    _check_reference_scores(name, metadata)
    env_id = env_id_of(metadata)
    episodes = list(_episodes(name, data, layout, action_space))
    if not any(len(e) for e in episodes):
        raise DatasetError(f"dataset {name!r} holds no steps")
    return OfflineDataset(name, path, env_id, observation_space, action_space, episodes, metadata)


def _short(err: BaseException) -> str:
    return " ".join(str(err).split())[:300] or type(err).__name__


def _check_reference_scores(name: str, metadata: dict[str, Any]) -> None:
    """Both of ``ref_min_score`` and ``ref_max_score`` or neither, finite, min < max."""
    low, high = metadata.get("ref_min_score"), metadata.get("ref_max_score")
    if low is None and high is None:
        return
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high))
    if not numbers or not np.isfinite([low, high]).all() or not low < high:
        raise DatasetError(
            f"dataset {name!r}: ref_min_score {low!r} and ref_max_score {high!r} must both be "
            "finite numbers, min < max"
        )


def _check_actions(name: str, space: gym.Space) -> None:
    if isinstance(space, gym.spaces.Discrete):
        return
    if isinstance(space, gym.spaces.MultiDiscrete) and space.nvec.ndim == 1:
        return
    raise DatasetError(
        f"dataset {name!r} has actions {space}: dqnlib learns Discrete (or MultiDiscrete) "
        "actions only, not continuous ones"
    )


def _episodes(name: str, data: Any, layout: Any, action_space: gym.Space) -> Iterator[Episode]:
    start = np.asarray(getattr(action_space, "start", 0))
    try:
        for i, raw in enumerate(data.iterate_episodes()):
            where = f"dataset {name!r} episode {i}"
            yield _episode(where, raw, layout, start)
    except (KeyError, ValueError, TypeError, OSError, IndexError) as err:
        if isinstance(err, DatasetError):
            raise
        raise DatasetError(f"dataset {name!r}: an episode cannot be read: {_short(err)}") from None


def _episode(where: str, raw: Any, layout: ObservationLayout, start: np.ndarray) -> Episode:
    fields = {}
    for key in ("observations", "actions", "rewards", "terminations", "truncations"):
        value = getattr(raw, key, None)
        if value is None:
            raise DatasetError(f"{where} has no {key}")
        fields[key] = value
    steps = len(fields["rewards"])
    observations = layout.encode(fields["observations"])
    actions = np.asarray(fields["actions"]).astype(np.int64) - start
    rewards = np.asarray(fields["rewards"], dtype=np.float64)
    terminations = np.asarray(fields["terminations"], dtype=bool)
    truncations = np.asarray(fields["truncations"], dtype=bool)
    lengths = {"observations": len(observations) - 1, "actions": len(actions)}
    lengths.update(terminations=len(terminations), truncations=len(truncations))
    for key, length in lengths.items():
        if length != steps:
            raise DatasetError(f"{where}: {key} hold {length} steps but rewards {steps}")
    if not np.isfinite(rewards).all():
        raise DatasetError(f"{where}: a reward is not finite")
    ends = np.flatnonzero(terminations[:-1] | truncations[:-1])
    if len(ends):
        raise DatasetError(f"{where} ends at step {ends[0]} before its last step {steps - 1}")
    return Episode(observations, actions, rewards, terminations, truncations)


def check_env_spaces(
    dataset: OfflineDataset, observation_space: gym.Space, action_space: gym.Space
) -> None:
    """The env's spaces must be the dataset's (the network trained on it plays the env).

    Args:
        dataset: The dataset.
        observation_space: The env's single observation space.
        action_space: The env's single action space.

    Raises:
        DatasetError: Naming the space that disagrees.
    """
    for what, ours, theirs in (
        ("observation", observation_space, dataset.observation_space),
        ("action", action_space, dataset.action_space),
    ):
        if ours != theirs:
            raise DatasetError(
                f"dataset {dataset.name!r} has {what} space {theirs} but the env has {ours}"
            )


class _IntoPart:
    """A partitioned memory's door with every transition sent to part ``part`` (what an
    ``NStepInlet`` fills, for a dataset's partition)."""

    def __init__(self, replay: Any, part: int) -> None:
        self.replay, self.part = replay, part
        self.observation_shape, self.observation_dtype = (
            replay.observation_shape,
            replay.observation_dtype,
        )
        self.action_shape, self.action_dtype = replay.action_shape, replay.action_dtype

    def extend(self, transitions: Any, parts: np.ndarray | None = None) -> np.ndarray:
        count = len(transitions["obs"])
        return self.replay.extend(transitions, np.full(count, self.part, dtype=np.int64))


def fill_replay(
    dataset: OfflineDataset,
    replay: TransitionSink,
    *,
    n_step: int = 1,
    gamma: float = 0.99,
    part: int = 0,
) -> int:
    """Every episode's n-step transitions into ``replay`` (through an ``NStepInlet``, the
    accumulator envs stepped by hand use): a termination ends the return (discount 0), a
    truncation, or an episode that stops without either, bootstraps from its last
    observation.

    Args:
        dataset: The dataset.
        replay: Where transitions go (``extend``), with the dataset's observation layout.
        n_step: Steps summed per transition.
        gamma: The discount of the n-step returns.
        part: The part of a partitioned memory every transition goes to (0: the main one, or
            the replay's own routing for a replay of one part).

    Returns:
        The number of transitions stored.
    """
    sink = replay if part == 0 else _IntoPart(replay, part)
    inlet = NStepInlet(sink, num_envs=1, n_step=n_step, gamma=gamma)
    stored = 0
    for episode in dataset.episodes:
        obs, last = episode.observations, len(episode) - 1
        for t in range(len(episode)):
            cut = episode.truncations[t] or (t == last and not episode.terminations[t])
            slots = inlet.add(
                obs[t : t + 1],
                episode.actions[t : t + 1],
                episode.rewards[t : t + 1],
                obs[t + 1 : t + 2],
                episode.terminations[t : t + 1],
                np.array([cut]),
            )
            stored += len(slots)
    return stored
