"""Minari datasets out: a trained run's policy, epsilon-greedy, recorded into a dataset whose
metadata carries the run's provenance (``dqnlib dataset RUN_DIR``)."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dqnlib._version import __version__
from dqnlib.envs.make import make_env
from dqnlib.evaluation import greedy_policy
from dqnlib.model_io import load_model
from dqnlib.offline.dataset import PROVENANCE_KEY, DatasetError, datasets_root
from dqnlib.spaces import action_offset, observation_layout


@dataclass
class RawEpisode:
    """One recorded episode as the env gave it (observations not encoded, actions as the
    env takes them).

    Args:
        observations: The T + 1 observations.
        actions: The T actions.
        rewards: The T rewards.
        terminations: Whether each step ended the episode in a terminal state.
        truncations: Whether each step ended it by a time limit.
    """

    observations: list[Any]
    actions: list[Any]
    rewards: list[float]
    terminations: list[bool]
    truncations: list[bool]


def _stack(values: Sequence[Any], space: gym.Space) -> Any:
    """Observations (or actions) of ``space`` stacked along a new first axis, entry by entry
    for Dict and Tuple spaces (the layout Minari stores)."""
    if isinstance(space, gym.spaces.Dict):
        return {name: _stack([v[name] for v in values], sub) for name, sub in space.spaces.items()}
    if isinstance(space, gym.spaces.Tuple):
        return tuple(_stack([v[i] for v in values], sub) for i, sub in enumerate(space.spaces))
    return np.stack([np.asarray(v, dtype=space.dtype) for v in values])


def write_dataset(
    dataset_id: str,
    episodes: Sequence[RawEpisode],
    env_id: str | None,
    observation_space: gym.Space,
    action_space: gym.Space,
    provenance: dict[str, Any],
    description: str,
) -> Path:
    """Write ``episodes`` as the Minari dataset ``dataset_id`` under ``datasets_root()``
    (``minari.create_dataset_from_buffers``), ``provenance`` in its metadata under
    ``PROVENANCE_KEY``.

    Args:
        dataset_id: The new dataset's id (Minari's form, e.g. ``cartpole/weak-v0``).
        episodes: The episodes.
        env_id: The registered env id the dataset names; None: none (spaces only).
        observation_space: The observations' space.
        action_space: The actions' space.
        provenance: JSON-able facts about the recording.
        description: The dataset's description.

    Returns:
        The dataset's ``data`` directory.

    Raises:
        DatasetError: If Minari is missing, the id is malformed or taken, or writing fails.
    """
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        raise DatasetError(
            "writing Minari datasets needs the offline extra: pip install 'dqnlib[offline]'"
        ) from None
    buffers = [
        EpisodeBuffer(
            id=i,
            observations=_stack(e.observations, observation_space),
            actions=_stack(e.actions, action_space),
            rewards=list(e.rewards),
            terminations=list(e.terminations),
            truncations=list(e.truncations),
            infos={},
        )
        for i, e in enumerate(episodes)
    ]
    spec = _storable_spec(env_id)
    try:
        with warnings.catch_warnings():  # author, email, permalink: in the provenance
            warnings.simplefilter("ignore", UserWarning)
            dataset = minari.create_dataset_from_buffers(
                dataset_id,
                buffers,
                env=spec,
                algorithm_name=str(provenance.get("algorithm", "dqnlib")),
                author="dqnlib",
                description=description,
                observation_space=observation_space,
                action_space=action_space,
            )
        dataset.storage.update_metadata({PROVENANCE_KEY: provenance})
    except (ValueError, OSError, TypeError, AssertionError) as err:
        message = " ".join(str(err).split())[:300] or type(err).__name__
        raise DatasetError(f"dataset {dataset_id!r} cannot be written: {message}") from None
    return datasets_root() / dataset_id / "data"


def check_new_id(dataset_id: str) -> None:
    """A dataset id Minari takes (``(namespace/)name-vN``) and no dataset holds yet.

    Args:
        dataset_id: The new dataset's id.

    Raises:
        DatasetError: If the id is malformed or a dataset of that id exists.
    """
    try:
        from minari.dataset.minari_dataset import parse_dataset_id
    except ImportError:
        raise DatasetError(
            "writing Minari datasets needs the offline extra: pip install 'dqnlib[offline]'"
        ) from None
    try:
        parse_dataset_id(dataset_id)
    except ValueError:
        raise DatasetError(
            f"dataset id {dataset_id!r} is malformed: Minari ids are (namespace/)name-vN, "
            "e.g. cartpole/weak-v0"
        ) from None
    if (datasets_root() / dataset_id).exists():
        raise DatasetError(
            f"dataset {dataset_id!r} exists already in {datasets_root()}: give a new id (or a "
            "new version, -v1)"
        )


def _storable_spec(env_id: str | None) -> gym.envs.registration.EnvSpec | None:
    """The registered spec of ``env_id`` in a form Minari can write as JSON: an entry point
    given as a callable is written as its import path (only the id is ever read back)."""
    if env_id is None or env_id not in gym.registry:
        return None
    spec = gym.spec(env_id)
    if callable(spec.entry_point):
        path = f"{spec.entry_point.__module__}:{spec.entry_point.__qualname__}"
        spec = dataclasses.replace(spec, entry_point=path)
    return spec


@dataclass(frozen=True)
class Recording:
    """What ``record_policy`` wrote.

    Args:
        path: The dataset's ``data`` directory.
        episodes: Episodes recorded.
        steps: Steps recorded.
        mean_return: The episodes' mean undiscounted return.
    """

    path: Path
    episodes: int
    steps: int
    mean_return: float


def record_policy(
    run_dir: str | Path,
    dataset_id: str,
    *,
    episodes: int,
    epsilon: float,
    seed: int = 0,
    best: bool = False,
) -> Recording:
    """Play a run's saved network epsilon-greedily for ``episodes`` episodes on its env and
    write them as a Minari dataset, with the run's provenance (run directory, config, model,
    epsilon, seed, dqnlib's version, the mean return) in the metadata.

    The first reset takes ``seed``, later ones continue its stream; the random actions and the
    epsilon draws come from a generator seeded with ``seed``.

    Args:
        run_dir: A finished run's directory (its ``model.pt``).
        dataset_id: The new dataset's id.
        episodes: Episodes to record (>= 1).
        epsilon: The probability of a uniformly random action at each step, in [0, 1].
        seed: Seeds the env and the random actions.
        best: Record ``model_best.pt`` instead of ``model.pt``.

    Returns:
        What was written.

    Raises:
        DatasetError: If an argument is out of range, or the dataset cannot be written.
        FileNotFoundError: If the run has no such model file.
        ModelFileError: If the model file cannot be read.
    """
    if episodes < 1:
        raise DatasetError(f"--episodes must be >= 1, got {episodes}")
    if not 0.0 <= epsilon <= 1.0:
        raise DatasetError(f"--epsilon must be in [0, 1], got {epsilon}")
    check_new_id(dataset_id)
    model = Path(run_dir) / ("model_best.pt" if best else "model.pt")
    network, config = load_model(model)
    env = make_env(config.env_id, **config.env_kwargs)
    played = _play(env, greedy_policy(network), episodes, epsilon, seed)
    returns = [float(sum(e.rewards)) for e in played]
    provenance = {
        "run_dir": str(Path(run_dir).resolve()),
        "model": model.name,
        "env_id": config.env_id,
        "env_kwargs": config.env_kwargs,
        "algorithm": f"dqnlib {config.agent.rule.name}",
        "policy": f"epsilon-greedy ({epsilon}) over the run's greedy network",
        "epsilon": epsilon,
        "episodes": episodes,
        "seed": seed,
        "mean_return": float(np.mean(returns)),
        "dqnlib_version": __version__,
        "config": config.to_dict(),
    }
    description = (
        f"{episodes} episodes of {config.env_id} recorded by dqnlib from {model} with "
        f"epsilon {epsilon} (seed {seed}); mean return {np.mean(returns):.1f}"
    )
    path = write_dataset(
        dataset_id,
        played,
        config.env_id,
        env.observation_space,
        env.action_space,
        provenance,
        description,
    )
    env.close()
    steps = sum(len(e.rewards) for e in played)
    return Recording(path, episodes, steps, float(np.mean(returns)))


def _play(env: gym.Env, policy: Any, episodes: int, epsilon: float, seed: int) -> list[RawEpisode]:
    """Epsilon-greedy episodes of ``policy`` (a batch of encoded observations -> indices)."""
    layout = observation_layout(env.observation_space)
    space, offset = env.action_space, action_offset(env.action_space)
    sizes = space.nvec if isinstance(space, gym.spaces.MultiDiscrete) else space.n
    rng = np.random.default_rng(seed)
    out = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        episode = RawEpisode([obs], [], [], [], [])
        done = False
        while not done:
            if rng.random() < epsilon:
                index = rng.integers(sizes)
            else:
                index = policy(layout.encode_one(obs))[0]
            action = index if offset is None else index + offset
            obs, reward, terminated, truncated, _ = env.step(action)
            episode.observations.append(obs)
            episode.actions.append(action)
            episode.rewards.append(float(reward))
            episode.terminations.append(bool(terminated))
            episode.truncations.append(bool(truncated))
            done = terminated or truncated
        out.append(episode)
    return out
