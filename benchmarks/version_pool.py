"""The child processes of `benchmarks.baseline_commit`: one per dqnlib version, serving
`version_worker.py` requests over a pipe, so two versions of the package never share a process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarks.harness import Measurement, Trial

WORKER = Path(__file__).resolve().with_name("version_worker.py")


class VersionWorker:
    """A child process serving `version_worker.py` requests for the dqnlib under `root`."""

    def __init__(self, root: Path, threads: int, cwd: Path) -> None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), *_pythonpath()])}
        self.root = root
        self.process = subprocess.Popen(
            [sys.executable, str(WORKER), "--root", str(root), "--threads", str(threads)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, cwd=cwd, text=True,
        )  # fmt: skip
        self.info: dict[str, Any] = {}

    def request(self, op: str, **fields: Any) -> dict[str, Any]:
        """Send one request, wait for its reply; `RuntimeError` when the child reports one."""
        assert self.process.stdin is not None and self.process.stdout is not None
        if self.process.poll() is None:
            self.process.stdin.write(json.dumps({"op": op, **fields}) + "\n")
            self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f"worker for {self.root} exited (code {self.process.wait()})")
        reply = json.loads(line)
        if not reply.pop("ok"):
            raise RuntimeError(reply["error"])
        return reply

    def close(self) -> None:
        """Ask the child to quit; kill it if it does not within 10 s."""
        try:
            if self.process.poll() is None and self.process.stdin is not None:
                self.process.stdin.write('{"op": "quit"}\n')
                self.process.stdin.close()
            self.process.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            self.process.kill()
            self.process.wait()


def _pythonpath() -> list[str]:
    return [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]


class Pool:
    """One worker per contender name for the whole run (both comparisons), closed together.

    Between comparisons `reset` makes each worker drop what the last one built (the agent,
    the floor), so a worker serves its contender's trials in each comparison in turn.
    """

    def __init__(self, threads: int, cwd: Path) -> None:
        self.threads, self.cwd = threads, cwd
        self.workers: dict[str, VersionWorker] = {}

    def spawn(self, roots: dict[str, Path]) -> None:
        """Start a child per contender name now, so they import in parallel (setup is untimed
        and ends before the first round, so nothing timed overlaps it)."""
        for name, root in roots.items():
            if name not in self.workers:
                self.workers[name] = VersionWorker(root, self.threads, self.cwd)

    def start(self, name: str, root: Path, dqnlib: bool = True) -> VersionWorker:
        """The worker of contender `name` on `root`, started if needed; a new one must answer
        ``hello`` (with `dqnlib`, after checking that it imports dqnlib from `root`)."""
        worker = self.workers.get(name)
        if worker is not None and worker.root != root:
            raise ValueError(f"contender {name} on {root}, its worker on {worker.root}")
        if worker is None:
            worker = self.workers[name] = VersionWorker(root, self.threads, self.cwd)
        if not worker.info:
            worker.info = worker.request("hello", dqnlib=dqnlib)
        return worker

    def reset(self) -> None:
        """Have every answering worker drop its agent and floor (between comparisons)."""
        for worker in self.workers.values():
            if worker.info and worker.process.poll() is None:
                worker.request("reset")

    def close(self) -> None:
        """Close every worker started so far."""
        for worker in self.workers.values():
            worker.close()
        self.workers.clear()


def remote(
    pool: Pool,
    name: str,
    root: Path,
    prepare: dict[str, Any] | None,
    trial: dict[str, Any],
    dqnlib: bool = True,
) -> Callable[[], Trial]:
    """Contender `name`'s setup: start a worker on `root` and send it `prepare` (untimed); each
    trial sends `trial` (with ``seed=ROUND`` appended to its overrides when it has any) and
    returns the reply's numbers as metrics."""

    def setup() -> Trial:
        worker = pool.start(name, root, dqnlib)
        if prepare is not None:
            worker.request(**prepare)

        def run(round_index: int) -> Measurement:
            request = dict(trial)
            if "overrides" in request:
                request["overrides"] = [*request["overrides"], f"seed={round_index}"]
            reply = worker.request(**request)
            return Measurement({k: float(v) for k, v in reply.items() if k != "steps"})

        return run

    return setup
