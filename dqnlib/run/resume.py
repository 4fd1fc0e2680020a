"""Reading a run directory: its config, and resuming the run from its newest checkpoint."""

from __future__ import annotations

import contextlib
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dqnlib import build_trainer
from dqnlib.config import Config, ConfigError, config_from_dict
from dqnlib.config.base import read_json_object
from dqnlib.run.checkpoint import (
    CheckpointError,
    CheckpointManager,
    atomic_write,
    remove_orphan_temporaries,
)
from dqnlib.run.files import RunDirError, check_compatible
from dqnlib.training.hooks import Callback
from dqnlib.training.trainer import Trainer

__all__ = ["RunDirError", "check_compatible", "load_config", "resume_trainer"]


def load_config(run_dir: str | Path) -> Config:
    """The resolved config a run directory was trained with.

    Args:
        run_dir: The run directory.

    Returns:
        The validated config of ``run_dir/config.json``.

    Raises:
        RunDirError: If there is no config.json or it is not a JSON object.
        ConfigError: If the config is invalid.
    """
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise RunDirError(f"{run_dir} is not a dqnlib run directory (no config.json)")
    try:
        data = read_json_object(path, "config")
    except ConfigError as err:
        raise RunDirError(str(err)) from None
    return config_from_dict(data)


#: Settings a user may change in config.json before ``--resume`` (to get out of trouble);
#: every other change is refused, because the checkpoint depends on it.
CHANGEABLE = ("agent.lr", "agent.lr_end", "agent.lr_steps", "divergence.", "train.total_steps")


def _flat(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict) and key not in ("env_kwargs", "objects", "args"):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _warn_decay_ends_early(config: Config, run_dir: Path) -> None:
    """Warn when a run extended past its learning-rate decay keeps ``agent.lr_end`` (0 stops
    learning) for the steps added."""
    agent, total = config.agent, config.train.total_steps
    if agent.lr_end is not None and agent.lr_steps is not None and agent.lr_steps < total:
        warnings.warn(
            f"the learning rate decays to agent.lr_end {agent.lr_end:g} by env step "
            f"{agent.lr_steps:,} and stays there up to the new total {total:,}; to stretch the "
            f"decay, set agent.lr_steps in {run_dir / 'config.json'}",
            stacklevel=3,
        )


def _reached(run_dir: Path, step: int) -> int:
    """The furthest env step the run got to: the checkpoint's it resumes from, or where it
    last ended (summary.json; a one-env run keeps an earlier boundary checkpoint)."""
    ended = 0
    with contextlib.suppress(ConfigError):
        value = read_json_object(run_dir / "summary.json", "summary").get("env_steps")
        ended = value if isinstance(value, int) and not isinstance(value, bool) else 0
    return max(step, ended)


def _check_total(total: int, reached: int, run_dir: Path) -> None:
    """Refuse a total below the step the run's checkpoints reached (resuming would cut the
    logs back and replace the final model with an older one)."""
    if total < reached:
        raise RunDirError(
            f"train.total_steps {total:,} is below env step {reached:,}, which {run_dir} has "
            f"already reached: give --steps {reached:,} or more (nothing was changed)"
        )


def config_changes(saved: dict[str, Any], config: Config) -> dict[str, tuple[Any, Any]]:
    """Keys whose value in ``config`` differs from the checkpoint's config: the changeable
    ones (key -> (before, after)); any other raises ``RunDirError`` naming it.

    Args:
        saved: The config a checkpoint recorded, as a dict.
        config: The config now (from config.json).

    Returns:
        The changed keys (flattened, dotted) and their (before, after) values.

    Raises:
        RunDirError: If a key outside ``CHANGEABLE`` changed.
    """
    # Settings newer than the checkpoint take their defaults on both sides; a config that
    # does not parse is compared as saved (the difference is named below).
    with contextlib.suppress(ConfigError):
        saved = json.loads(config_from_dict(saved).to_json())
    before = _flat(json.loads(json.dumps(saved)))  # tuples and lists alike
    after = _flat(json.loads(config.to_json()))
    changed = {
        k: (before.get(k), after.get(k))
        for k in sorted(set(before) | set(after))
        if before.get(k) != after.get(k)
    }
    for key, (old, new) in changed.items():
        if not key.startswith(CHANGEABLE):
            raise RunDirError(
                f"config.json changed {key} from {old!r} to {new!r} since the checkpoint, which "
                f"depends on it: put it back, or start a new run with the change (dqnlib train "
                f"--config RUN_DIR/config.json --set {key}=... --run-dir NEW_DIR)"
            )
    return changed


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
    it is used; CSV logs are cut back to the checkpoint, so no row is duplicated or lost;
    temporary files a killed run left are removed.

    Args:
        run_dir: The run directory.
        total_steps: The run's new ``train.total_steps`` (written back to config.json); None:
            unchanged.
        callbacks: Extra callbacks, as the run had them (their number must match the checkpoint's).
        progress: Whether to show a progress bar; None: when stderr is a terminal.

    Returns:
        The trainer and the checkpoint's env step.

    Raises:
        RunDirError: If the directory holds no usable config or checkpoint, the checkpoint was
            written by 0.1.0 or by another network, or the config changed where the checkpoint
            depends on it.
    """
    config = load_config(run_dir)
    remove_orphan_temporaries(Path(run_dir))  # a killed run's half-written model.pt or config
    if total_steps is not None:
        config.train.total_steps = total_steps
        config.validate()
        _warn_decay_ends_early(config, Path(run_dir))
    manager = CheckpointManager(Path(run_dir) / "checkpoints", config.checkpoint.keep)
    try:
        state, step = manager.load_latest(prefer_boundary=config.train.num_envs == 1)
    except CheckpointError as err:
        raise RunDirError(str(err)) from None
    _check_total(config.train.total_steps, _reached(Path(run_dir), step), Path(run_dir))
    saved_config = state.get("extra", {}).get("config")
    if saved_config is None:
        raise RunDirError(
            f"the checkpoints of {run_dir} were written by dqnlib 0.1.0, whose checkpoint "
            "layout this version does not read: finish that run with dqnlib 0.1.0"
        )
    changes = config_changes(saved_config, config)
    trainer = build_trainer(config, run_dir, callbacks=callbacks, progress=progress, resuming=True)
    try:  # on any failure (Ctrl-C while a distributed run's shards load) its processes stop
        check_compatible(state["extra"]["meta"], trainer, f"checkpoint of {run_dir}")
        try:
            trainer.load_state_dict(state)
        except ValueError as err:
            raise RunDirError(f"checkpoint of {run_dir}: {err}") from None
    except BaseException:
        trainer.close()
        raise
    for key, (before, after) in changes.items():
        if key == "agent.lr":
            trainer.agent.set_learning_rate(after)
        trainer.record_event("resume", change=f"{key} {before} -> {after}")
    for superseded in manager.retire_after(step):
        trainer.record_event("resume", change=f"checkpoint {superseded} superseded, removed")
    if total_steps is not None:  # a later plain --resume keeps the new total
        atomic_write(Path(run_dir) / "config.json", trainer.config.to_json().encode())
    return trainer, step
