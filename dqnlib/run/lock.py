"""An exclusive lock on a run directory, so that two processes never train into one.

The lock is ``RUN_DIR/.lock``, held with ``fcntl.flock`` for as long as the process holds it
and holding JSON about the holder (pid, host, start time, command). The kernel releases a
flock when its process dies, so a lock file left by a dead process is simply taken over.
A forked child (a subprocess vector env, say) does not keep its parent's lock.

Network filesystems: ``flock`` is only as good as the filesystem's locking. NFS mounted
without a lock manager (``nolock``, or NFSv3 without ``lockd``) and some FUSE filesystems
(sshfs, some cloud-storage mounts) either refuse locks (``No locks available``) or lock only
on the machine that asked, so two machines may both get the lock. Keep run directories on a
local disk, or on a filesystem with working locks, and start any one run on one machine only.
A lock that must be removed by hand: ``dqnlib unlock RUN_DIR`` (``break_lock``), which
refuses while a process holds it; deleting ``RUN_DIR/.lock`` is safe only then too.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shlex
import socket
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import Any

LOCK_NAME = ".lock"
_HELD: set[int] = set()  # descriptors of the locks this process holds


def _close_in_child() -> None:
    for fd in _HELD:
        os.close(fd)  # the child's copy only: the parent keeps its lock
    _HELD.clear()


os.register_at_fork(after_in_child=_close_in_child)


class RunLockError(ValueError):
    """A run directory could not be locked or unlocked."""


class RunLockedError(RunLockError):
    """The run directory is locked by another process (or another lock of this one)."""


def _read_holder(path: Path) -> dict[str, Any]:
    """The holder information in a lock file; empty when unreadable."""
    try:
        holder = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return holder if isinstance(holder, dict) else {}


def _describe(holder: dict[str, Any]) -> str:
    if not holder:
        return "another process (its lock file has no holder information yet)"
    text = (
        f"pid {holder.get('pid')} on host {holder.get('host')} "
        f"(started {holder.get('started')}: {holder.get('command')})"
    )
    return " ".join(text.split())  # one line, whatever the file holds


def _locked_error(run_dir: Path, holder: dict[str, Any]) -> RunLockedError:
    return RunLockedError(
        f"run directory {run_dir} is locked by {_describe(holder)}: wait for it or stop it; "
        f"if no such process runs, `dqnlib unlock {run_dir}` removes the lock (deleting "
        f"{run_dir / LOCK_NAME} by hand is safe only when no process holds it)"
    )


def _open_lock_file(path: Path) -> int:
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise RunLockError(f"{path} is a symlink: remove it and try again") from None
        raise RunLockError(f"cannot open the lock file {path}: {err.strerror}") from None


def _try_flock(fd: int, path: Path) -> bool:
    """Take the flock on ``fd`` if free; False when another open file holds it."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as err:
        raise RunLockError(
            f"cannot lock {path}: {err.strerror} (the filesystem may not support locks: "
            f"keep run directories on a local disk)"
        ) from None
    return True


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd`` (not removed or replaced)."""
    try:
        named = os.stat(path, follow_symlinks=False)
    except FileNotFoundError:
        return False
    held = os.fstat(fd)
    return (named.st_dev, named.st_ino) == (held.st_dev, held.st_ino)


class RunLock:
    """Exclusive lock on ``run_dir`` (created if missing); a context manager.

    ``acquire()`` raises ``RunLockedError`` naming the holder when another process, or another
    ``RunLock`` in this one, holds the lock.

    Args:
        run_dir: The run directory (created on ``acquire`` if missing).
        command: The command recorded as the holder's; None: this process's ``sys.argv``.
    """

    def __init__(self, run_dir: str | Path, command: str | None = None) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_NAME
        self.command = shlex.join(sys.argv) if command is None else command
        self._fd: int | None = None
        self._pid = os.getpid()

    @property
    def held(self) -> bool:
        """Whether this lock is acquired."""
        return self._fd is not None and self._pid == os.getpid()

    def acquire(self) -> None:
        """Take the lock and record this process as its holder."""
        if self._fd is not None:
            raise _locked_error(self.run_dir, _read_holder(self.path))
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            raise RunLockError(f"run directory {self.run_dir} is not a directory") from None
        while True:
            fd = _open_lock_file(self.path)
            try:
                if not _try_flock(fd, self.path):
                    raise _locked_error(self.run_dir, _read_holder(self.path))
            except BaseException:
                os.close(fd)
                raise
            if _same_file(fd, self.path):
                break
            os.close(fd)  # the file was unlocked and removed meanwhile: lock the new one
        holder = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": self.command,
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(holder).encode(), 0)
        os.fsync(fd)
        self._fd, self._pid = fd, os.getpid()
        _HELD.add(fd)

    def release(self) -> None:
        """Remove the lock file and drop the lock; nothing when not held (or in a forked child,
        which does not hold its parent's lock)."""
        if self._fd is None or self._pid != os.getpid():
            return
        if _same_file(self._fd, self.path):
            self.path.unlink(missing_ok=True)
        _HELD.discard(self._fd)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.release()


def _pid_alive(pid: Any) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _holder_state(holder: dict[str, Any]) -> str:
    if holder.get("host") != socket.gethostname():
        return "which may still run on that machine"
    if _pid_alive(holder.get("pid")):
        return "which is running"
    return "which has exited, but a process it started still holds the lock"


def break_lock(run_dir: str | Path, force: bool = False) -> dict[str, Any] | None:
    """Remove ``run_dir``'s lock file and return its holder information (None: no lock file).

    A lock that a process still holds is refused with ``RunLockedError`` unless ``force``;
    a forced break lets a second process in beside the first, so it is refused still when
    its holder runs on this machine (stop that one first): ``force`` is for a lock whose
    holder is on another machine (a network filesystem) or has exited.

    Args:
        run_dir: The run directory.
        force: Whether to remove a lock that a process still holds (not a live one here).

    Returns:
        The holder's pid, host, start time and command, or None when there was no lock file.

    Raises:
        RunLockedError: If a process holds the lock and not ``force``.
        RunLockError: If the lock file cannot be opened (e.g. a symlink).
    """
    run_dir = Path(run_dir)
    path = run_dir / LOCK_NAME
    if not os.path.lexists(path):
        return None
    holder = _read_holder(path)
    live_here = holder.get("host") == socket.gethostname() and _pid_alive(holder.get("pid"))
    if force and not live_here:
        path.unlink(missing_ok=True)
        return holder
    fd = _open_lock_file(path)
    try:
        if not _try_flock(fd, path):
            then = (
                "--force does not break a lock whose holder runs on this machine: stop it first"
                if force
                else "stop it first, or force the break"
            )
            raise RunLockedError(
                f"run directory {run_dir} is locked by {_describe(holder)}, "
                f"{_holder_state(holder)}: {then}"
            )
        path.unlink(missing_ok=True)
    finally:
        os.close(fd)
    return holder
