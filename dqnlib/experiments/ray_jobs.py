"""Running an experiment's ``dqnlib train`` commands as Ray tasks, on this machine or a
cluster, instead of child processes: each task starts the command in a Ray worker and
returns its exit code. On a cluster the experiment directory must be on storage every node
sees (the runs write their run directories and logs there)."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path
from typing import Any

from dqnlib.distributed.ray_session import RaySession


def run_command(command: list[str], log: str, env: dict[str, str]) -> int:
    """In a Ray worker: run ``command`` with its output appended to ``log``; its exit code.
    A cancelled task stops the command (SIGTERM, then SIGKILL after 10 s)."""
    from dqnlib.experiments.children import die_with_parent

    with open(log, "ab") as handle:
        process = subprocess.Popen(
            command,
            stdout=handle,
            stderr=subprocess.STDOUT,
            env={**os.environ, **env},
            stdin=subprocess.DEVNULL,
            preexec_fn=die_with_parent,
        )
        try:
            return process.wait()
        except BaseException:  # cancelled: Ray raises in the task
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            raise


class RayProcess:
    """A Ray task running one command, with the parts of ``subprocess.Popen`` the runner
    uses (``poll``, ``returncode``, ``terminate``, ``kill``, ``wait``)."""

    def __init__(self, ref: Any) -> None:
        self.ref = ref
        self.returncode: int | None = None

    def poll(self) -> int | None:
        """The exit code once the task is done, else None (a lost task: -1)."""
        import ray

        if self.returncode is None:
            ready, _ = ray.wait([self.ref], timeout=0)
            if ready:
                try:
                    self.returncode = int(ray.get(self.ref))
                except (ray.exceptions.RayError, ValueError):
                    self.returncode = -1
        return self.returncode

    def terminate(self) -> None:
        """Cancel the task: its command gets SIGTERM (a checkpointed run stays resumable)."""
        import ray

        ray.cancel(self.ref, force=False)

    def kill(self) -> None:
        """Kill the task's worker process (its command gets SIGTERM as its parent dies)."""
        import ray

        ray.cancel(self.ref, force=True)

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the task; ``subprocess.TimeoutExpired`` after ``timeout`` seconds."""
        import ray

        ready, _ = ray.wait([self.ref], timeout=timeout)
        if not ready:
            raise subprocess.TimeoutExpired("ray task", timeout or 0)
        code = self.poll()
        return -1 if code is None else code


class RayLauncher:
    """Starts commands as Ray tasks of 1 CPU each on the Ray at ``address`` (None: a local
    Ray with its files under ``exp_dir/ray`` or a short temp path); ``close`` stops it."""

    def __init__(self, address: str | None, exp_dir: Path, cpus: int) -> None:
        import ray

        self.address = address
        self.session = RaySession(address, exp_dir, max(cpus, os.cpu_count() or 1))
        self.remote = ray.remote(num_cpus=1, max_retries=0)(run_command)

    def describe(self) -> str:
        """Where the tasks run: the local Ray's files, or the cluster's address."""
        if self.session.temp_dir is not None:
            return f"a local Ray, its files in {self.session.temp_dir}"
        return f"the Ray at {self.address}"

    def start(self, command: list[str], log: Path, env: dict[str, str]) -> RayProcess:
        """Run ``command`` in a task, its output appended to ``log``."""
        return RayProcess(self.remote.remote(command, str(log), env))

    def close(self) -> None:
        """Stop the local Ray (or leave the cluster)."""
        self.session.close()
