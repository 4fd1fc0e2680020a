"""A local Ray's processes stopped even when the process that started them is SIGKILLed.

Ray's raylet and GCS notice a dead driver within seconds, but its dashboard and runtime-env
agents can outlive it for minutes. ``Reaper`` starts a small watcher process (in a session
of its own, so a signal to the run's group does not reach it) that waits on a pipe from the
run; when the pipe closes (the run ended, normally or killed) it stops every Ray process that
holds a file under the session's temporary directory (SIGTERM, then SIGKILL).

    python dqnlib/distributed/reaper.py TEMP_DIR RUN_PID  # reads stdin to EOF, then reaps

It imports nothing but the standard library (and is run by its path, not through the
package), so it is up at once.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

#: Seconds the reaper gives a process between SIGTERM and SIGKILL.
GRACE_S = 2.0


def ray_processes_using(directory: Path, spare: int | None = None) -> list[int]:
    """Process ids (this one's and ``spare``'s aside) of Ray processes that hold a file under
    ``directory`` open or name it on their command line.

    Args:
        directory: A local Ray's temporary directory.
        spare: A process id left out (the run's own, which holds Ray's driver logs).

    Returns:
        The process ids (empty where ``/proc`` is not there).
    """
    root, found, ray_home = str(directory.resolve()), [], _ray_home()
    proc = Path("/proc")
    if not proc.is_dir():
        return found
    for entry in proc.iterdir():
        if not entry.name.isdigit() or int(entry.name) in (os.getpid(), spare):
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            if not (cmdline.startswith("ray::") or (ray_home and ray_home in cmdline)):
                continue  # not one of Ray's programs or workers
            named = root in cmdline
            if not named:
                named = any(os.readlink(fd).startswith(root) for fd in (entry / "fd").iterdir())
        except OSError:  # gone, or not ours to look at
            continue
        if named:
            found.append(int(entry.name))
    return found


def reap(directory: Path, spare: int | None = None, grace: float = GRACE_S) -> list[int]:
    """SIGTERM the Ray processes using ``directory``, then SIGKILL those left after ``grace``.

    Args:
        directory: A local Ray's temporary directory.
        spare: A process id left alone (the run's own).
        grace: Seconds between the two signals.

    Returns:
        The process ids signalled.
    """
    pids = ray_processes_using(directory, spare)
    for pid in pids:
        _signal(pid, signal.SIGTERM)
    deadline = time.monotonic() + grace
    while time.monotonic() < deadline and any(_alive(pid) for pid in pids):
        time.sleep(0.05)
    for pid in pids:
        _signal(pid, signal.SIGKILL)
    return pids


def _signal(pid: int, signum: int) -> None:
    with contextlib.suppress(OSError):
        os.kill(pid, signum)


def _ray_home() -> str | None:
    """Where the ray package lives (its raylet, GCS and agents run from there)."""
    spec = importlib.util.find_spec("ray")
    return None if spec is None or spec.origin is None else str(Path(spec.origin).parent)


def _alive(pid: int) -> bool:
    """Running: not gone, and not a zombie waiting for its parent."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


class Reaper:
    """The watcher of one local Ray session: started before Ray, ``close`` after Ray's own
    shutdown (it then stops any process left and exits); if this process dies first, the
    watcher sees its pipe close and does the same.

    Args:
        directory: The session's temporary directory.
    """

    def __init__(self, directory: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, __file__, str(directory), str(os.getpid())],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )

    def close(self, timeout: float = 3 * GRACE_S) -> None:
        """Close the pipe and wait for the watcher to finish (at most ``timeout`` seconds).

        Args:
            timeout: Seconds to wait.
        """
        if self.process.stdin is not None and not self.process.stdin.closed:
            self.process.stdin.close()
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def main(argv: list[str] | None = None) -> int:
    """Wait for stdin to close, then reap the directory named in ``argv``.

    Args:
        argv: ``[TEMP_DIR, RUN_PID]``; None: ``sys.argv[1:]``.

    Returns:
        0.
    """
    directory, run_pid = sys.argv[1:] if argv is None else argv
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run's Ctrl-C is the run's to handle
    while sys.stdin.buffer.read(4096):
        pass
    reap(Path(directory), spare=int(run_pid))
    return 0


if __name__ == "__main__":
    sys.exit(main())
