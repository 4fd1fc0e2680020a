"""Checkpoint files: atomic writes, a manifest with a checksum, the last K kept, safe loading."""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
from pathlib import Path
from typing import Any

from dqnlib.serialization import dumps, loads

FORMAT_VERSION = 1
_PREFIX = "ckpt-"


class CheckpointError(RuntimeError):
    """A checkpoint could not be written or no valid checkpoint could be read."""


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that ``path`` is either the old file or the whole new one:
    a temporary file in the same directory, fsync, rename, fsync of the directory."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class CheckpointManager:
    """Saves numbered checkpoints in ``directory`` and finds the newest one that is intact.

    Each checkpoint is ``ckpt-<step>.pt`` (tensors and plain data only) beside
    ``ckpt-<step>.json``, a manifest holding the payload's SHA-256, size and step. The manifest
    is written last, so a checkpoint without one is incomplete and ignored.
    """

    def __init__(self, directory: str | Path, keep: int = 3) -> None:
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.directory = Path(directory)
        self.keep = keep

    def _payload_path(self, step: int) -> Path:
        return self.directory / f"{_PREFIX}{step:012d}.pt"

    def steps(self) -> list[int]:
        """Steps of the checkpoints that have a manifest, oldest first."""
        if not self.directory.is_dir():
            return []
        found = []
        for manifest in self.directory.glob(f"{_PREFIX}*.json"):
            try:
                found.append(int(manifest.stem.removeprefix(_PREFIX)))
            except ValueError:
                continue
        return sorted(found)

    def save(self, state: dict[str, Any], step: int) -> Path:
        """Write a checkpoint of ``state`` at ``step``; on failure the older ones stay intact."""
        payload_path = self._payload_path(step)
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            data = dumps(state)
            atomic_write(payload_path, data)
            manifest = {
                "format": FORMAT_VERSION,
                "step": step,
                "bytes": len(data),
                "sha256": hashlib.sha256(data).hexdigest(),
                "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            }
            atomic_write(payload_path.with_suffix(".json"), json.dumps(manifest).encode())
        except OSError as err:
            raise CheckpointError(
                f"could not write checkpoint {payload_path}: {err}; "
                f"the previous checkpoints are untouched"
            ) from err
        self._prune()
        return payload_path

    def _prune(self) -> None:
        for step in self.steps()[: -self.keep]:
            path = self._payload_path(step)
            path.with_suffix(".json").unlink(missing_ok=True)
            path.unlink(missing_ok=True)
        for stale in self.directory.glob(f".{_PREFIX}*.tmp-*"):
            stale.unlink(missing_ok=True)

    def load(self, step: int) -> dict[str, Any]:
        """Read and verify the checkpoint at ``step``; raise ``CheckpointError`` naming it."""
        path = self._payload_path(step)
        try:
            manifest = json.loads(path.with_suffix(".json").read_text())
            data = path.read_bytes()
        except (OSError, ValueError) as err:
            raise CheckpointError(f"checkpoint {path} is unreadable: {err}") from None
        if len(data) != manifest.get("bytes") or (
            hashlib.sha256(data).hexdigest() != manifest.get("sha256")
        ):
            raise CheckpointError(f"checkpoint {path} is corrupt or truncated (checksum mismatch)")
        try:
            return loads(data, source=path)
        except ValueError as err:
            raise CheckpointError(str(err)) from None

    def load_latest(self) -> tuple[dict[str, Any], int]:
        """The newest intact checkpoint and its step; a bad newer one is reported and skipped."""
        steps = self.steps()
        if not steps:
            raise CheckpointError(f"no checkpoint in {self.directory}")
        for step in reversed(steps):
            try:
                return self.load(step), step
            except CheckpointError as err:
                warnings.warn(f"{err}; trying the one before it", stacklevel=2)
        raise CheckpointError(f"no intact checkpoint in {self.directory}")
