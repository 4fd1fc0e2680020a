"""A run directory: its config.json, logs and checkpoints; resuming the run it holds."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dqnlib.callbacks import Callback, CheckpointCallback
from dqnlib.checkpoint import CheckpointError, CheckpointManager, atomic_write
from dqnlib.config import Config, config_from_dict
from dqnlib.loop import Trainer
from dqnlib.run_log import RunLogger, check_fresh


class RunDirError(ValueError):
    """A run directory is missing, already used, or holds no usable checkpoint."""


def network_meta(trainer: Trainer) -> dict[str, Any]:
    """What a checkpoint must agree on with the trainer that loads it."""
    space = trainer.env.single_observation_space
    return {
        "env_id": trainer.env.spec.id if trainer.env.spec else None,
        "observation_shape": list(space.shape),
        "observation_dtype": str(space.dtype),
        "n_actions": trainer.agent.n_actions,
        "parameters": {k: list(v.shape) for k, v in trainer.agent.q_network.state_dict().items()},
    }


def check_compatible(saved: dict[str, Any], trainer: Trainer, source: str) -> None:
    """Raise ``RunDirError`` naming the first difference between a checkpoint and ``trainer``."""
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


def attach_run_dir(trainer: Trainer, config: Config, run_dir: Path, *, resuming: bool) -> None:
    """Give ``trainer`` its logger and checkpoints in ``run_dir`` and write config.json.

    A directory that already holds a run is refused unless ``resuming``.
    """
    if run_dir.exists() and not run_dir.is_dir():
        raise RunDirError(f"--run-dir {run_dir} is a file, not a directory")
    if not resuming and (run_dir / "config.json").exists():
        raise RunDirError(
            f"run directory {run_dir} already holds a run: resume it with "
            f"`dqnlib train --resume {run_dir}` or choose another --run-dir"
        )
    if not resuming:
        check_fresh(run_dir)
    trainer.logger = RunLogger(run_dir)
    if not resuming:
        (run_dir / "config.json").write_text(config.to_json())
    if config.checkpoint.every_steps > 0:
        manager = CheckpointManager(run_dir / "checkpoints", config.checkpoint.keep)
        trainer.callbacks.append(
            CheckpointCallback(
                manager,
                config.checkpoint.every_steps,
                extra=lambda: {"meta": network_meta(trainer), "config_lr": config.agent.lr},
            )
        )


def load_config(run_dir: str | Path) -> Config:
    """The resolved config a run directory was trained with."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise RunDirError(f"{run_dir} is not a dqnlib run directory (no config.json)")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise RunDirError(f"{path} is unreadable: {err}") from None
    if not isinstance(data, dict):
        raise RunDirError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return config_from_dict(data)


def resume_trainer(
    run_dir: str | Path,
    *,
    total_steps: int | None = None,
    callbacks: Sequence[Callback] = (),
    progress: bool | None = None,
) -> tuple[Trainer, int]:
    """Rebuild a run from ``run_dir/config.json`` and load its newest intact checkpoint.

    Returns the trainer and the checkpoint's env step. ``total_steps`` extends (or shortens)
    the run. A corrupt newest checkpoint is reported (a warning naming it) and the one before
    it is used; CSV logs are cut back to the checkpoint, so no row is duplicated or lost.
    """
    from dqnlib.build import build_trainer

    config = load_config(run_dir)
    if total_steps is not None:
        config.train.total_steps = total_steps
        config.validate()
    trainer = build_trainer(config, run_dir, callbacks=callbacks, progress=progress, resuming=True)
    manager = CheckpointManager(Path(run_dir) / "checkpoints", config.checkpoint.keep)
    try:
        state, step = manager.load_latest()
    except CheckpointError as err:
        raise RunDirError(str(err)) from None
    check_compatible(state["extra"]["meta"], trainer, f"checkpoint of {run_dir}")
    try:
        trainer.load_state_dict(state)
    except ValueError as err:
        raise RunDirError(f"checkpoint of {run_dir}: {err}") from None
    saved_lr = state["extra"].get("config_lr")
    if saved_lr is not None and saved_lr != config.agent.lr:  # changed in config.json
        trainer.agent.set_learning_rate(config.agent.lr)
        trainer.record_event("resume", change=f"agent.lr {saved_lr} -> {config.agent.lr}")
    if total_steps is not None:  # a later plain --resume keeps the new total
        atomic_write(Path(run_dir) / "config.json", trainer.config.to_json().encode())
    return trainer, step
