"""A run's replay out as a Minari dataset (``dqnlib dataset RUN_DIR --from-replay``).

What a replay holds is rows ``(obs, action, reward, discount, next_obs)``, not episodes. With
one-step returns (``returns.n_step`` 1) every row is one env step exactly, so episodes are
rebuilt by chaining the rows in the order they were stored (the oldest first): a row whose
discount is 0 ends its episode by termination; where the next row does not start at this
row's ``next_obs`` (an episode that ended by truncation, a row routed to another part, rows
of several envs interleaved, or the oldest rows overwritten), the episode is cut there, as a
truncation, so a learner bootstraps from its last observation as the run did.

Preserved: every stored transition of the run's own parts (main and each partition but
those filled from a dataset), bit for bit as stored (observations as encoded, rewards as
float32). Not preserved: n-step rows (refused: their rewards are sums), priorities, infos,
episode boundaries the chain cannot see, the order of rows across parts, transitions no
longer in the replay, the n-step windows still pending at the checkpoint.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from dqnlib._version import __version__
from dqnlib.config import config_from_dict
from dqnlib.envs.make import make_env
from dqnlib.offline.dataset import DatasetError
from dqnlib.offline.record import RawEpisode, Recording, check_new_id, write_dataset
from dqnlib.run.checkpoint import CheckpointManager
from dqnlib.spaces import action_offset, observation_layout


def storage_order(storage: Mapping[str, Any]) -> np.ndarray:
    """The rows of a saved ``ArrayStorage`` in the order they were written, oldest first
    (a full storage's cursor points at its oldest row).

    Args:
        storage: An ``ArrayStorage.state_dict()``.

    Returns:
        Row indices.
    """
    size = int(storage["size"])
    return np.roll(np.arange(size), -int(storage["cursor"]) % max(size, 1))


def chain_episodes(rows: Mapping[str, np.ndarray]) -> Iterator[tuple[int, int, bool]]:
    """Where the rows (in stored order) form episodes: ``(first, last, terminated)`` for each
    run of rows in which every row starts at the previous row's ``next_obs`` and only the
    last may have discount 0.

    Args:
        rows: ``obs``, ``discount`` and ``next_obs`` arrays, in stored order.

    Yields:
        The first and last row of each episode, and whether it ended by termination.
    """
    count = len(rows["discount"])
    if count == 0:
        return
    terminal = np.asarray(rows["discount"]) == 0
    follows = (rows["next_obs"][:-1] == rows["obs"][1:]).reshape(count - 1, -1).all(axis=1)
    ends = [*np.flatnonzero(terminal[:-1] | ~follows).tolist(), count - 1]
    first = 0
    for last in ends:
        yield first, last, bool(terminal[last])
        first = last + 1


def _parts(replay: Mapping[str, Any], config: Any) -> list[tuple[str, Mapping[str, Any]]]:
    """The saved storages of the run's own experience, by part name (dataset parts left out)."""
    if "partitions" not in replay:
        return [("main", replay["storage"])]
    named = [("main", replay["main"]["storage"])]
    for partition, saved in zip(config.replay.partitions, replay["partitions"], strict=True):
        if partition.dataset is None:
            named.append((partition.name, saved["storage"]))
    return named


def _refuse(run_dir: Path, config: Any) -> None:
    """One-line refusals for replays whose rows are not one env step each."""
    if config.network.recurrent is not None:
        raise DatasetError(f"{run_dir}: a recurrent run stores sequences, not transitions")
    if config.returns.n_step != 1:
        raise DatasetError(
            f"{run_dir}: its replay stores {config.returns.n_step}-step returns, not the "
            "one-step rewards a dataset holds: export a run with returns.n_step=1, or record "
            "its policy (--episodes N --epsilon E)"
        )
    if config.offline.dataset is not None:
        raise DatasetError(
            f"{run_dir}: an offline run's replay is its dataset {config.offline.dataset}"
        )


def export_replay(run_dir: str | Path, dataset_id: str) -> Recording:
    """Write the replay of ``run_dir``'s latest checkpoint as the Minari dataset
    ``dataset_id``, episodes rebuilt as the module says, with the run's provenance.

    Args:
        run_dir: A run's directory (config.json and checkpoints/).
        dataset_id: The new dataset's id.

    Returns:
        What was written (``mean_return``: over the rebuilt episodes, cut ones included).

    Raises:
        DatasetError: If the id is malformed or taken, the run has no readable config, its
            replay is not one of one-step transitions, it is empty, or writing fails.
        CheckpointError: If it has no intact checkpoint.
    """
    run_dir = Path(run_dir)
    check_new_id(dataset_id)
    try:
        config = config_from_dict(json.loads((run_dir / "config.json").read_text()))
    except (OSError, ValueError) as err:
        raise DatasetError(f"{run_dir}: config.json cannot be read: {err}") from None
    _refuse(run_dir, config)
    state, step = CheckpointManager(run_dir / "checkpoints").load_latest()
    if state.get("distributed") or state.get("replay") is None:
        raise DatasetError(f"{run_dir}: a distributed run's replay is not in its checkpoints")
    env = make_env(config.env_id, **config.env_kwargs)
    layout = observation_layout(env.observation_space)
    if layout.structured:
        raise DatasetError(f"{run_dir}: exporting Dict or Tuple observations is not supported")
    offset = action_offset(env.action_space)
    episodes, counts = [], {}
    for name, storage in _parts(state["replay"], config):
        if not {"obs", "next_obs"} <= set(storage):
            raise DatasetError(f"{run_dir}: part {name!r} keeps frames once, not observations")
        order = storage_order(storage)
        rows = {
            k: np.asarray(storage[k])[order]
            for k in ("obs", "action", "reward", "discount", "next_obs")
        }
        counts[name] = len(order)
        for first, last, terminated in chain_episodes(rows):
            episodes.append(_episode(rows, first, last, terminated, env.observation_space, offset))
    env.close()
    if not episodes:
        raise DatasetError(f"{run_dir}: its replay holds no transitions at step {step}")
    returns = [float(sum(e.rewards)) for e in episodes]
    steps = sum(counts.values())
    provenance = {
        "run_dir": str(run_dir.resolve()),
        "source": "replay",
        "checkpoint_step": step,
        "parts": counts,
        "env_id": config.env_id,
        "env_kwargs": config.env_kwargs,
        "algorithm": f"dqnlib {config.agent.rule.name}",
        "policy": "the run's own experience (its replay at the checkpoint)",
        "episodes": len(episodes),
        "mean_return": float(np.mean(returns)),
        "dqnlib_version": __version__,
        "config": config.to_dict(),
    }
    description = (
        f"{steps} transitions of {config.env_id} from the replay of {run_dir} at step {step}, "
        f"chained into {len(episodes)} episodes by dqnlib"
    )
    path = write_dataset(
        dataset_id,
        episodes,
        config.env_id,
        env.observation_space,
        env.action_space,
        provenance,
        description,
    )
    return Recording(path, len(episodes), steps, float(np.mean(returns)))


def _episode(
    rows: Mapping[str, np.ndarray],
    first: int,
    last: int,
    terminated: bool,
    space: gym.Space,
    offset: Any,
) -> RawEpisode:
    """Rows ``first..last`` as one episode, observations in the env space's dtype."""
    obs = np.concatenate([rows["obs"][first : last + 1], rows["next_obs"][last : last + 1]])
    actions = rows["action"][first : last + 1]
    if offset is not None:
        actions = actions + offset
    length = last - first + 1
    ends = [False] * (length - 1)
    return RawEpisode(
        list(obs.astype(space.dtype, copy=False)),
        list(actions),
        [float(r) for r in rows["reward"][first : last + 1]],
        [*ends, terminated],
        [*ends, not terminated],
    )
