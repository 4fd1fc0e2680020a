"""Checkpoint files: atomic writes, a manifest with a checksum, the last K kept, safe loading."""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
from pathlib import Path
from typing import Any

from dqnlib.run.faults import fault
from dqnlib.run.serialization import dumps, loads

FORMAT_VERSION = 1
_PREFIX = "ckpt-"


class CheckpointError(RuntimeError):
    """A checkpoint could not be written or no valid checkpoint could be read."""


def fsync_dir(directory: Path) -> None:
    """Force a directory's entries (a rename, a new or deleted file) onto the disk.

    Args:
        directory: The directory.
    """
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that ``path`` is either the old file or the whole new one:
    a temporary file in the same directory, fsync, rename, fsync of the directory. The
    temporaries a killed writer left for ``path`` go first.

    Args:
        path: The file to write.
        data: Its new contents.
    """
    remove_orphan_temporaries(path.parent, f".{path.name}.tmp-*")
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _step_of(path: Path) -> int | None:
    """The step in a checkpoint file's name; None unless the name is the one ``save`` gives."""
    digits = path.stem.removeprefix(_PREFIX)
    if path.stem == digits or not (digits.isascii() and digits.isdigit()):
        return None
    step = int(digits)
    return step if f"{step:012d}" == digits else None


def _orphan_temporary(path: Path) -> bool:
    """Whether ``atomic_write``'s temporary ``path`` is this process's or a dead process's;
    another live process's file is never touched."""
    pid = path.name.rpartition(".tmp-")[2]
    if not pid.isascii() or not pid.isdigit():
        return False
    if int(pid) == os.getpid():
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def remove_orphan_temporaries(directory: Path, pattern: str = ".*.tmp-*") -> None:
    """Delete the temporaries of ``atomic_write`` in ``directory`` that no live process owns
    (a writer killed between writing and renaming leaves one).

    Args:
        directory: The directory searched (not recursively).
        pattern: The glob of the temporaries; default every ``atomic_write`` temporary.
    """
    for temporary in Path(directory).glob(pattern):
        if _orphan_temporary(temporary):
            temporary.unlink(missing_ok=True)


def _read_manifest(path: Path) -> dict[str, Any]:
    """A checkpoint's manifest, checked for the keys ``load`` needs."""
    try:
        text = path.read_bytes()
    except OSError as err:
        raise CheckpointError(f"checkpoint manifest {path} is unreadable: {err}") from None
    if not text:
        raise CheckpointError(f"checkpoint manifest {path} is empty (0 bytes)")
    try:
        manifest = json.loads(text)
    except ValueError as err:
        raise CheckpointError(f"checkpoint manifest {path} is not JSON: {err}") from None
    if not isinstance(manifest, dict):
        raise CheckpointError(f"checkpoint manifest {path} is not a JSON object")
    for key, kind in (("step", int), ("bytes", int), ("sha256", str)):
        value = manifest.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise CheckpointError(f"checkpoint manifest {path} has no valid {key!r}: {value!r}")
    return manifest


def _payload_step(state: Any) -> int | None:
    """The step a trainer's state dict records (``state["state"]["step"]``), if it has one."""
    inner = state.get("state") if isinstance(state, dict) else None
    step = inner.get("step") if isinstance(inner, dict) else None
    return step if isinstance(step, int) and not isinstance(step, bool) else None


class CheckpointManager:
    """Saves numbered checkpoints in ``directory`` and finds the newest one that is intact.

    Each checkpoint is ``ckpt-<step>.pt`` (tensors and plain data only) beside
    ``ckpt-<step>.json``, a manifest holding the payload's SHA-256, size and step. The manifest
    is written last, so a checkpoint without one is incomplete and ignored. A checkpoint whose
    name, manifest and payload disagree on the step (a renamed file) is refused. Pruning keeps
    the last ``keep`` checkpoints and every step in ``protected`` (see ``keep_step``).

    Args:
        directory: Where the checkpoints are (created on the first save).
        keep: How many of the newest unprotected checkpoints pruning keeps (>= 1).

    Raises:
        ValueError: If ``keep`` < 1.
    """

    def __init__(self, directory: str | Path, keep: int = 3) -> None:
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.directory = Path(directory)
        self.keep = keep
        self.protected: set[int] = set()

    def _payload_path(self, step: int) -> Path:
        return self.directory / f"{_PREFIX}{step:012d}.pt"

    def steps(self) -> list[int]:
        """Steps of the checkpoints that have a manifest, oldest first."""
        if not self.directory.is_dir():
            return []
        found = (_step_of(manifest) for manifest in self.directory.glob(f"{_PREFIX}*.json"))
        return sorted(step for step in found if step is not None)

    def keep_step(self, step: int) -> None:
        """Protect the checkpoint at ``step`` from pruning (the last healthy one, say).

        Args:
            step: A step with a checkpoint.

        Raises:
            ValueError: If there is no checkpoint at ``step``.
        """
        if step not in self.steps():
            raise ValueError(f"no checkpoint at step {step} in {self.directory} to keep")
        self.protected.add(step)

    def save(
        self, state: dict[str, Any], step: int, *, boundary: bool = True, resume_here: bool = False
    ) -> Path:
        """Write a checkpoint of ``state`` at ``step``; on failure the older ones stay intact.

        ``boundary`` and ``resume_here`` are recorded in the manifest;
        ``load_latest(prefer_boundary=True)`` prefers checkpoints with either.

        Args:
            state: The state to save (tensors, arrays and plain data).
            step: The env step, the checkpoint's name.
            boundary: Whether every env had just finished its episode.
            resume_here: Whether a resume starts here even mid-episode (a divergence stop's
                restored healthy networks).

        Returns:
            The payload's path.

        Raises:
            CheckpointError: If writing fails (the older checkpoints stay intact).
        """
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
                "boundary": bool(boundary),
                "resume_here": bool(resume_here),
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
        """Delete all but the newest ``keep`` unprotected checkpoints (manifest first: a crash
        in between leaves an ignored payload), payloads without a manifest older than the
        newest checkpoint, and the temporary files of this process or of dead ones."""
        steps = self.steps()
        unprotected = [step for step in steps if step not in self.protected]
        for step in unprotected[: -self.keep]:
            path = self._payload_path(step)
            path.with_suffix(".json").unlink(missing_ok=True)
            fault("checkpoint.prune")
            path.unlink(missing_ok=True)
        for payload in self.directory.glob(f"{_PREFIX}*.pt"):
            step = _step_of(payload)
            orphan = step is not None and not payload.with_suffix(".json").exists()
            if orphan and step < steps[-1]:
                payload.unlink(missing_ok=True)
        remove_orphan_temporaries(self.directory, f".{_PREFIX}*.tmp-*")

    def _unreadable_manifests(self, newer_than: int, named: list[str]) -> list[str]:
        """Why each newer checkpoint not tried (``load_latest`` preferred an older boundary
        one) has a manifest that cannot be read: such a one is skipped by name, not silently."""
        found = []
        for step in self.steps():
            path = self._payload_path(step).with_suffix(".json")
            if step <= newer_than or any(str(path) in reason for reason in named):
                continue
            try:
                _read_manifest(path)
            except CheckpointError as err:
                found.append(str(err))
        return found

    def retire_after(self, step: int) -> list[int]:
        """Remove the checkpoints newer than ``step`` (manifest first), which a resume from
        ``step`` supersedes: left, they would crowd the resumed run's own out of the newest
        ``keep`` and could be taken by a later resume.

        Args:
            step: The step a resume started from.

        Returns:
            The steps removed.
        """
        newer = [s for s in self.steps() if s > step]
        for old in newer:
            path = self._payload_path(old)
            path.with_suffix(".json").unlink(missing_ok=True)
            path.unlink(missing_ok=True)
        return newer

    def load(self, step: int) -> dict[str, Any]:
        """Read and verify the checkpoint at ``step``; raise ``CheckpointError`` naming it.

        Args:
            step: The checkpoint's step.

        Returns:
            The saved state.

        Raises:
            CheckpointError: If the manifest or payload is missing, unreadable, corrupt, or names
                another step.
        """
        path = self._payload_path(step)
        manifest = _read_manifest(path.with_suffix(".json"))
        if manifest["step"] != step:
            raise CheckpointError(
                f"checkpoint {path} is step {manifest['step']} by its manifest but {step} by "
                f"its name (a renamed file?)"
            )
        try:
            data = path.read_bytes()
        except OSError as err:
            raise CheckpointError(f"checkpoint {path} is unreadable: {err}") from None
        if not data:
            raise CheckpointError(f"checkpoint {path} is empty (0 bytes)")
        if len(data) != manifest["bytes"]:
            raise CheckpointError(
                f"checkpoint {path} is corrupt or truncated ({len(data)} bytes, its manifest "
                f"says {manifest['bytes']})"
            )
        if hashlib.sha256(data).hexdigest() != manifest["sha256"]:
            raise CheckpointError(f"checkpoint {path} is corrupt or truncated (checksum mismatch)")
        try:
            state = loads(data, source=path)
        except ValueError as err:
            raise CheckpointError(str(err)) from None
        own = _payload_step(state)
        if own is not None and own != step:
            raise CheckpointError(
                f"checkpoint {path} holds the state of step {own}, not {step} (a renamed file?)"
            )
        return state

    def _preferred(self, step: int) -> bool:
        """Taken at an episode boundary, or marked as where a resume starts."""
        try:
            manifest = _read_manifest(self._payload_path(step).with_suffix(".json"))
        except CheckpointError:
            return False
        return bool(manifest.get("boundary", True) or manifest.get("resume_here", False))

    def load_latest(self, prefer_boundary: bool = False) -> tuple[dict[str, Any], int]:
        """The newest intact checkpoint and its step; bad newer ones are skipped and named in
        one warning (or, when none is intact, in the error). ``prefer_boundary``: take the
        newest intact checkpoint taken at an episode boundary (or marked ``resume_here``)
        before any newer one taken mid-episode (with one env, resuming from it is exact: the
        steps since are replayed).

        Args:
            prefer_boundary: Whether checkpoints taken at an episode boundary come first.

        Returns:
            The state and its step.

        Raises:
            CheckpointError: If there is no checkpoint, or none is intact.
        """
        steps = list(reversed(self.steps()))
        if not steps:
            raise CheckpointError(f"no checkpoint in {self.directory}")
        if prefer_boundary:
            steps.sort(key=lambda step: not self._preferred(step))  # stable: newest first
        refused = []
        for step in steps:
            try:
                state = self.load(step)
            except CheckpointError as err:
                refused.append(str(err))
                continue
            refused += self._unreadable_manifests(newer_than=step, named=refused)
            if refused:
                warnings.warn(
                    f"skipped {len(refused)} checkpoint(s): {'; '.join(refused)}", stacklevel=2
                )
            return state, step
        raise CheckpointError(f"no intact checkpoint in {self.directory}: {'; '.join(refused)}")
