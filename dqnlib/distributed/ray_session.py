"""Starting and stopping the Ray a distributed run uses: a local Ray whose temporary files go
to a directory the run controls (its socket paths short enough for Unix), or a running
cluster joined by address."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import secrets
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from dqnlib.distributed.reaper import Reaper
from dqnlib.run.signals import SIGNALS

#: Unix socket paths hold at most 107 bytes (``sun_path``); Ray puts its sockets at
#: ``TEMP/session_YYYY-MM-DD_HH-MM-SS_ffffff_PID/sockets/plasma_store`` and similar.
SOCKET_PATH_LIMIT = 107
SOCKET_TAIL = len("/session_2026-01-01_00-00-00_000000_4194304/sockets/plasma_store") + 8


def ray_available() -> bool:
    """Whether Ray can be imported here (``pip install dqnlib[distributed]``)."""
    return importlib.util.find_spec("ray") is not None


def fits_socket_limit(directory: Path) -> bool:
    """Whether Ray's socket paths under ``directory`` stay within the Unix limit.

    Args:
        directory: A directory for Ray's temporary files (resolved; it need not exist).

    Returns:
        True if its resolved path and Ray's longest socket tail fit ``SOCKET_PATH_LIMIT`` bytes.
    """
    return len(str(directory.resolve()).encode()) + SOCKET_TAIL <= SOCKET_PATH_LIMIT


def choose_temp_dir(run_dir: Path | None) -> tuple[Path, bool]:
    """Where a local Ray keeps its temporary files: ``run_dir/ray`` when its socket paths fit
    the limit, else a new short directory under the system temp directory. Returns the
    directory and whether it is a fallback of ours (removed when Ray stops).

    Args:
        run_dir: The run's directory; None: the fallback.

    Returns:
        The directory (a fallback is created here, ``run_dir/ray`` is not), and whether it is
            a fallback.

    Raises:
        RuntimeError: If the system temp directory's path is too long for the fallback too.
    """
    if run_dir is not None:
        inside = Path(run_dir).resolve() / "ray"
        if fits_socket_limit(inside):
            return inside, False
    short = Path(tempfile.mkdtemp(prefix="dqnray-"))
    if not fits_socket_limit(short):
        shutil.rmtree(short, ignore_errors=True)
        raise RuntimeError(
            f"the system temp directory {tempfile.gettempdir()} is too long a path for Ray's "
            f"sockets ({SOCKET_PATH_LIMIT} bytes at most): set TMPDIR to a shorter one"
        )
    return short, True


_starting = False
"""True while ``ray.init`` runs here, for ``_apart_at_fork``."""


def _apart_at_fork() -> None:
    """In a child forked while Ray starts (its GCS, raylet, dashboard): a process group of its
    own and SIGTERM not held back, so Ctrl-C in a terminal or ``timeout``'s SIGTERM, sent to
    the group, reaches this process alone (Ray's processes would stop at once and take the
    shards' replay with them; this one checkpoints first, then stops them)."""
    if _starting:
        with contextlib.suppress(OSError):
            os.setpgid(0, 0)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})


os.register_at_fork(after_in_child=_apart_at_fork)


@contextlib.contextmanager
def _starting_apart() -> Iterator[None]:
    """While ``ray.init`` runs: its processes apart (``_apart_at_fork``; Ray starts them with
    a ``preexec_fn``, so fork hooks run), and SIGTERM held back here, so that Ray's own
    SIGTERM handlers never run; the handlers found are put back, then a SIGTERM that came
    meanwhile is handled by them."""
    global _starting
    handlers = {s: h for s in SIGNALS if (h := signal.getsignal(s)) is not None}
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    _starting = True
    try:
        yield
    finally:
        _starting = False
        if threading.current_thread() is threading.main_thread():
            for signum, handler in handlers.items():
                signal.signal(signum, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


class RaySession:
    """The Ray of one run. ``address`` None starts a local Ray (``num_cpus`` logical CPUs,
    no dashboard, no usage report), shut down by ``close``; an address joins that cluster,
    and ``close`` only disconnects. A Ray this process had already started is used as it is
    and left running. A local Ray's processes are started apart from this process's group
    (see ``_starting_apart``), so that a signal to the group reaches only this process, which
    then stops them; a ``Reaper`` stops those left if this process is killed.

    Args:
        address: None: start a local Ray; "auto" or a ``ray://host:port`` URL: join that cluster.
        run_dir: The run's directory, under which a local Ray keeps its temporary files (see
            ``choose_temp_dir``); None: a short temp directory. Unused when joining a cluster.
        num_cpus: The logical CPUs a local Ray offers; unused when joining a cluster.

    Raises:
        RuntimeError: If no temporary directory has a path short enough for Ray's sockets.
        Interrupted: If SIGINT or SIGTERM came while Ray started (under ``StopSignals``).
    """

    def __init__(self, address: str | None, run_dir: Path | None, num_cpus: int) -> None:
        import ray

        self.began = time.perf_counter()
        """When the session began to start Ray (``time.perf_counter``)."""
        self.temp_dir: Path | None = None
        self._reaper: Reaper | None = None
        self._remove_temp = False
        self._owned = False
        if ray.is_initialized():
            return
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # nothing leaves the machine
        env_vars = {
            "OMP_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "PYTHONPATH": os.pathsep.join(
                filter(None, [os.getcwd(), os.environ.get("PYTHONPATH")])
            ),
        }
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
            "runtime_env": {"env_vars": env_vars},
        }
        if address is None:
            # Token auth with a token of this run, so Ray writes none to ~/.ray.
            os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(32))
            self.temp_dir, self._remove_temp = choose_temp_dir(run_dir)
            self.temp_dir.mkdir(parents=True, exist_ok=True)
            self._reaper = Reaper(self.temp_dir)  # stops what this process cannot, killed
            kwargs.update(num_cpus=num_cpus, _temp_dir=str(self.temp_dir))
        else:
            kwargs["address"] = address
            del kwargs["include_dashboard"]
        self._owned = True
        try:
            with _starting_apart():
                ray.init(**kwargs)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Shut down (a local Ray) or disconnect (a cluster); remove a fallback temp dir."""
        if not self._owned:
            return
        import ray

        self._owned = False
        ray.shutdown()
        if self._reaper is not None:  # a process Ray's shutdown left is stopped now
            self._reaper.close()
        if self._remove_temp and self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
