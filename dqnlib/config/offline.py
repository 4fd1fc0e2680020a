"""The offline section: a run that learns from a dataset instead of stepping an env, and the
keys such a run refuses (they only act on env steps)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

from dqnlib.config.base import ConfigError
from dqnlib.config.fields import NonEmpty, Section

ENV_ONLY = {
    "train.learning_starts": 0,
    "train.train_every": 1,
    "train.gradient_steps": 1,
    "train.num_envs": 1,
    "exploration.eps_start": 0.0,
    "exploration.eps_end": 0.0,
    "exploration.random_episode_every": None,
    "distributed.actors": 0,
}
"""The keys an offline run holds at these values (each step of its loop is one gradient step
on the dataset, and nothing explores): ``dqnlib offline`` sets them, and any other value is
refused."""


@dataclass
class OfflineConfig(Section, key="offline"):
    """Offline (batch) learning from a Minari dataset (``dqnlib offline``)."""

    dataset: Annotated[str | None, NonEmpty()] = None
    """A local Minari dataset: its id (looked up in ``MINARI_DATASETS_PATH``, as Minari does)
    or its path; null: an online run. Set, every step of the run is one gradient step on the
    dataset: ``train.total_steps``, ``eval.every_steps`` and ``checkpoint.every_steps`` count
    gradient steps, evaluation plays ``env_id`` greedily, and the env-only keys
    (``train.learning_starts``, ``train_every``, ``gradient_steps``, ``num_envs``, the
    exploration, ``distributed.actors``) keep the values of ``ENV_ONLY``."""


def _value(config: Any, key: str) -> Any:
    section, _, name = key.partition(".")
    return getattr(getattr(config, section), name, None)


def check_offline(config: Any) -> None:
    """An offline run's config holds ``ENV_ONLY``'s values, one replay part and the replay
    learner; an online run's dataset partitions need one process.

    Args:
        config: The whole ``Config``.

    Raises:
        ConfigError: Naming the first key an offline run refuses.
    """
    if config.offline.dataset is None:
        if config.distributed.actors and any(p.dataset for p in config.replay.partitions):
            raise ConfigError(
                "replay.partitions[].dataset is for one-process runs: a distributed run's "
                "shards do not load datasets (distributed.actors 0, or drop the dataset)"
            )
        return
    for key, wanted in ENV_ONLY.items():
        actual = _value(config, key)
        if actual != wanted:
            raise ConfigError(
                f"{key} is an env-only key, held at {wanted!r} in an offline run (offline.dataset "
                f"set: one gradient step per step, no exploration); got {actual!r}"
            )
    if config.learner.name != "replay":
        raise ConfigError(
            f"learner must be 'replay' in an offline run (offline.dataset set), got "
            f"{config.learner.name!r}"
        )
    if config.replay.partitions:
        raise ConfigError(
            "replay.partitions must be empty in an offline run (offline.dataset set): the "
            "dataset is the whole memory"
        )
