"""``DatasetSource``: what the one trainer runs over in an offline run. Each step is one
gradient step on the dataset (the trainer's replay schedule takes it), so every count of the
loop (``train.total_steps``, evaluation, checkpoints) is in gradient steps."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from dqnlib.config import Config, ConfigError
from dqnlib.episodes import StepOutcome
from dqnlib.offline.dataset import OfflineDataset, check_env_spaces, fill_replay, load_dataset
from dqnlib.replay.protocol import TransitionSink

if TYPE_CHECKING:  # a type only: the trainer's evaluations, a row above this one
    from dqnlib.training.hooks import EvalResult


class DatasetSource:
    """A ``Source`` whose steps are gradient steps on a dataset already in the replay: each
    ``step`` counts one and reports the dataset's largest |reward| (what the divergence
    guard scales its bound by); it finishes no episodes. ``env`` is the env evaluation plays
    (its spaces are the dataset's).

    Args:
        env: A vector env of the dataset's env (one env).
        max_abs_reward: The dataset's largest |reward|.
    """

    learns = False
    num_envs = 1

    def __init__(self, env: gym.vector.VectorEnv, max_abs_reward: float) -> None:
        self._env = env
        self.max_abs_reward = float(max_abs_reward)
        self.step_count = 0
        self.dropped = 0

    @property
    def env(self) -> gym.vector.VectorEnv:
        """The dataset's env (never stepped here)."""
        return self._env

    @property
    def at_episode_boundary(self) -> bool:
        """Always: a resume of an offline run is exact at every step."""
        return True

    def start(self) -> None:
        """Nothing to reset: the dataset is in the replay."""

    def step(self) -> StepOutcome:
        """One more gradient step due (the trainer's schedule takes it)."""
        self.step_count += 1
        return StepOutcome(1, [], self.max_abs_reward)

    def final_rows(self) -> list[tuple[str, dict[str, Any]]]:
        """No rows of its own."""
        return []

    def reset_finished(self) -> None:
        """No episodes end here."""

    def state_dict(self) -> dict[str, Any]:
        """The gradient steps counted."""
        return {"step_count": self.step_count}

    def load_state_dict(self, saved: Mapping[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            saved: What ``state_dict()`` returned.
        """
        self.step_count = int(saved["step_count"])

    def close(self) -> None:
        """Close the env."""
        self._env.close()


def open_dataset(config: Config) -> OfflineDataset | None:
    """The dataset of an offline run (None for an online one), with ``replay.capacity`` set
    to its size in ``config`` (the record of what ran).

    Args:
        config: The run's config (``offline.dataset``; ``replay.capacity`` rewritten).

    Returns:
        The dataset, or None when ``offline.dataset`` is null.

    Raises:
        DatasetError: If the dataset cannot be found or used.
        ConfigError: If it holds fewer transitions than ``train.batch_size``.
    """
    if config.offline.dataset is None:
        return None
    dataset = load_dataset(config.offline.dataset)
    if dataset.transitions < config.train.batch_size:
        raise ConfigError(
            f"train.batch_size must be <= the dataset's {dataset.transitions} transitions, got "
            f"{config.train.batch_size}"
        )
    config.replay.capacity = dataset.transitions
    return dataset


def dataset_source(
    config: Config, dataset: OfflineDataset, env: gym.vector.VectorEnv, replay: TransitionSink
) -> DatasetSource:
    """Check the env's spaces against the dataset's, put the dataset's n-step transitions
    (``returns``) into ``replay`` and return the source over it.

    Args:
        config: The run's config (``returns.n_step``, ``returns.gamma``).
        dataset: What ``open_dataset`` loaded.
        env: The run's vector env (one env).
        replay: The agent's replay (empty).

    Returns:
        The source.

    Raises:
        DatasetError: If a space of the env disagrees with the dataset's.
    """
    check_env_spaces(dataset, env.single_observation_space, env.single_action_space)
    fill_replay(dataset, replay, n_step=config.returns.n_step, gamma=config.returns.gamma)
    largest = max(float(np.abs(e.rewards).max(initial=0.0)) for e in dataset.episodes)
    return DatasetSource(env, largest)


def open_partition_datasets(config: Config) -> dict[int, OfflineDataset]:
    """The datasets of ``replay.partitions[].dataset`` by partition index, each partition's
    ``capacity`` set to its dataset's size in ``config`` (the record of what ran).

    Args:
        config: The run's config (its partitions' capacities rewritten).

    Returns:
        The datasets by partition index (empty without dataset partitions).

    Raises:
        DatasetError: If a dataset cannot be found or used.
    """
    datasets = {}
    for i, partition in enumerate(config.replay.partitions):
        if partition.dataset is not None:
            datasets[i] = load_dataset(partition.dataset)
            partition.capacity = datasets[i].transitions
    return datasets


def fill_partitions(
    config: Config,
    datasets: Mapping[int, OfflineDataset],
    env: gym.vector.VectorEnv,
    replay: TransitionSink,
) -> None:
    """Put each dataset's n-step transitions into its partition (part ``index + 1`` of the
    partitioned memory), its spaces checked against the env's first.

    Args:
        config: The run's config (``returns``).
        datasets: What ``open_partition_datasets`` loaded.
        env: The run's vector env.
        replay: The agent's partitioned memory (empty).

    Raises:
        DatasetError: If a space of the env disagrees with a dataset's.
    """
    for index, dataset in datasets.items():
        check_env_spaces(dataset, env.single_observation_space, env.single_action_space)
        r = config.returns
        fill_replay(dataset, replay, n_step=r.n_step, gamma=r.gamma, part=index + 1)


def normalized_columns(
    dataset: OfflineDataset | None,
) -> Callable[[EvalResult], dict[str, float]] | None:
    """An offline run's extra eval.csv column: ``normalized_return``, the evaluation's mean
    return normalised by the dataset's reference scores (``OfflineDataset.normalized``).

    Args:
        dataset: The run's dataset (None: an online run).

    Returns:
        The column's function, or None without a dataset or without reference scores.
    """
    if dataset is None or dataset.reference_scores is None:
        return None

    def columns(result: EvalResult) -> dict[str, float]:
        return {"normalized_return": dataset.normalized(result.mean)}

    return columns
