"""The files around a run: its directory's logger, config.json and checkpoints, and the
record a checkpoint keeps of the network it belongs to."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dqnlib.config import Config
from dqnlib.run.checkpoint import CheckpointManager, atomic_write
from dqnlib.run.log import RunLogger, check_fresh, check_no_links
from dqnlib.spaces import observation_layout
from dqnlib.training.checkpoints import CheckpointCallback
from dqnlib.training.trainer import Trainer


class RunDirError(ValueError):
    """A run directory is missing, already used, or holds no usable checkpoint."""


def network_meta(trainer: Trainer) -> dict[str, Any]:
    """What a checkpoint must agree on with the trainer that loads it.

    Args:
        trainer: The trainer.

    Returns:
        The env id, observation shape and dtype, action count(s) and parameter shapes.
    """
    layout = observation_layout(trainer.env.single_observation_space)
    return {
        "env_id": trainer.env.spec.id if trainer.env.spec else None,
        "observation_shape": list(layout.shape),
        "observation_dtype": str(layout.dtype),
        "n_actions": _plain(trainer.agent.n_actions),
        "parameters": {k: list(v.shape) for k, v in trainer.agent.q_network.state_dict().items()},
    }


def _plain(n_actions: int | tuple[int, ...]) -> int | list[int]:
    return list(n_actions) if isinstance(n_actions, tuple) else n_actions


def check_compatible(saved: dict[str, Any], trainer: Trainer, source: str) -> None:
    """Raise ``RunDirError`` naming the first difference between a checkpoint and ``trainer``.

    Args:
        saved: What ``network_meta`` recorded in the checkpoint.
        trainer: The trainer that loads it.
        source: The checkpoint, for the message.

    Raises:
        RunDirError: If the observation shape or dtype, the action count or a parameter shape
            differs.
    """
    current = network_meta(trainer)
    for key in ("observation_shape", "observation_dtype", "n_actions"):
        if saved[key] != current[key]:
            raise RunDirError(f"{source}: {key} is {saved[key]} there but {current[key]} here")
    ours, theirs = current["parameters"], saved["parameters"]
    for name in sorted(set(ours) | set(theirs)):
        if ours.get(name) != theirs.get(name):
            raise RunDirError(
                f"{source}: network parameter {name} has shape {theirs.get(name)} there "
                f"but {ours.get(name)} here (a different network architecture)"
            )


def check_run_dir(run_dir: Path, *, resuming: bool) -> None:
    """Refuse a ``run_dir`` that is a file, or (unless ``resuming``) holds a run already.

    Args:
        run_dir: The run directory.
        resuming: Whether it may hold a run already.

    Raises:
        RunDirError: If ``run_dir`` is a file, or holds config.json and not ``resuming``.
        RunFilesError: If it holds log CSVs of an earlier run and not ``resuming``, or a run
            file or ``checkpoints/`` in it is a symlink.
    """
    if run_dir.exists() and not run_dir.is_dir():
        raise RunDirError(f"--run-dir {run_dir} is a file, not a directory")
    check_no_links(run_dir)
    if not resuming and (run_dir / "config.json").exists():
        raise RunDirError(
            f"run directory {run_dir} already holds a run: resume it with "
            f"`dqnlib train --resume {run_dir}` or choose another --run-dir"
        )
    if not resuming:
        check_fresh(run_dir)


def open_run_dir(
    config: Config, run_dir: Path, *, resuming: bool
) -> tuple[RunLogger, list[CheckpointCallback]]:
    """The logger and checkpoints of a run in ``run_dir``; config.json written (unless
    ``resuming``). A directory that already holds a run is refused unless ``resuming``.

    Args:
        config: The config written to config.json (what ran) and into every checkpoint.
        run_dir: The run directory.
        resuming: Whether the directory may hold the run already.

    Returns:
        The run's logger, and its ``CheckpointCallback`` (none when
        ``config.checkpoint.every_steps`` is 0), to be given to the trainer.

    Raises:
        RunDirError: If ``run_dir`` is a file, or holds config.json and not ``resuming``.
        RunFilesError: If it holds log CSVs of an earlier run and not ``resuming``, or a run
            file or ``checkpoints/`` in it is a symlink.
    """
    check_run_dir(run_dir, resuming=resuming)
    logger = RunLogger(run_dir)
    if not resuming:
        atomic_write(run_dir / "config.json", config.to_json().encode())
    if config.checkpoint.every_steps == 0:
        return logger, []
    manager = CheckpointManager(run_dir / "checkpoints", config.checkpoint.keep)

    def extra(trainer: Trainer) -> dict[str, Any]:
        return {"meta": network_meta(trainer), "config": config.to_dict()}

    return logger, [CheckpointCallback(manager, config.checkpoint.every_steps, extra=extra)]
