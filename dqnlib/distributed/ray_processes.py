"""The processes of a Ray run: its actors and shards started (or one line saying why not),
one that died restarted or given up (each an event for events.csv), all of them stopped."""

from __future__ import annotations

import time
from typing import Any

from dqnlib.distributed.layout import Layout
from dqnlib.distributed.ray_parts import (
    ActorProcess,
    ProcessSetup,
    ShardProcess,
    ShardReplayBuild,
    ping,
)
from dqnlib.training.state import SOURCE_FAILED

#: Seconds to wait for the actors and shards to start before giving up.
START_TIMEOUT_S = 120.0


def task_error_line(error: Exception) -> str:
    """``Type: message`` of what a Ray task raised (its cause), on one line.

    Args:
        error: A ``ray.exceptions.RayTaskError``.

    Returns:
        The cause's type and the last line of its message.
    """
    cause = getattr(error, "cause", None) or error
    lines = [line.strip() for line in str(cause).splitlines() if line.strip()]
    return f"{type(cause).__name__}: {lines[-1] if lines else ''}".rstrip(": ")


class ActorsDeadError(RuntimeError):
    """Every actor of the run died and was given up; the message says how the last one did."""


class StartError(OSError):
    """A Ray actor or shard of the run could not start: its ``__init__`` raised (the message
    ends with its error), or Ray found no CPU for it in time. An ``OSError``, so the CLI
    prints it as one line."""


class RayProcesses:
    """The actor and shard processes of a Ray run (started here, each with Ray's restarts),
    their process ids, lives and restarts; ``events`` holds what happened to them since the
    run last took it (``actor_started`` for each actor first).

    Args:
        layout: The run's layout: its config, settings and spaces.
        codec: How the actors pack their blocks (``packing.choose_codec``).

    Raises:
        StartError: If a process's ``__init__`` raised, or they did not all start within
            ``START_TIMEOUT_S`` seconds (the started ones are stopped first).
    """

    def __init__(self, layout: Layout, codec: Any) -> None:
        import ray

        settings = layout.settings
        restarts = {"max_restarts": settings.max_restarts, "max_task_retries": 0}
        actor_class = ray.remote(ActorProcess).options(num_cpus=1, **restarts)
        shard_class = ray.remote(ShardProcess).options(num_cpus=0, **restarts)
        setup = ProcessSetup.here(layout.config.imports)
        self.shard_handles = [
            shard_class.remote(ShardReplayBuild(layout, i), setup) for i in range(settings.shards)
        ]
        self.actor_handles = [
            actor_class.remote(layout.config, layout.actor_kwargs(i, codec), setup)
            for i in range(settings.actors)
        ]
        self.incarnations = [0] * settings.actors
        self.restarts = [0] * settings.actors
        self.alive = [True] * settings.actors
        self.shard_alive = [True] * settings.shards
        try:
            self.uses_priorities = [
                bool(u)
                for u in ray.get(
                    [h.uses_priorities.remote() for h in self.shard_handles],
                    timeout=START_TIMEOUT_S,
                )
            ]
            pids = ray.get([h.pid.remote() for h in self.actor_handles], timeout=START_TIMEOUT_S)
            self.shard_pids = ray.get(
                [h.pid.remote() for h in self.shard_handles], timeout=START_TIMEOUT_S
            )
        except ray.exceptions.RayActorError as err:  # its __init__ raised: name the cause
            self.kill()
            lines = [line.strip() for line in str(err).splitlines() if line.strip()]
            raise StartError(f"a Ray actor of the run could not start: {lines[-1]}") from None
        except ray.exceptions.GetTimeoutError:
            cpus = ray.cluster_resources().get("CPU", 0)
            self.kill()
            raise StartError(
                f"Ray could not start {settings.actors} actors (1 CPU each) and "
                f"{settings.shards} shards within {START_TIMEOUT_S:.0f} s: "
                f"the cluster has {cpus:.0f} CPUs"
            ) from None
        self.actor_pids = list(pids)
        self.events: list[tuple[str, dict[str, Any]]] = [
            ("actor_started", {"actor": i, "pid": pid}) for i, pid in enumerate(pids)
        ]

    def actor_raised(self, actor: int, why: str, weights: Any, version: int) -> None:
        """``actor``'s env or policy raised in a block (its process lives on): the process is
        killed, so that Ray restarts it as after a death (it counts against
        ``distributed.max_restarts``), or it is given up; the event names ``why``.

        Args:
            actor: The actor's index.
            why: What was raised, on one line.
            weights: The object reference of the learner's weights.
            version: Their update count.

        Raises:
            ActorsDeadError: If every actor has died.
        """
        import ray

        if not self.alive[actor]:
            return
        handle, old = self.actor_handles[actor], self.actor_pids[actor]
        ray.kill(handle, no_restart=False)
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline and ping(handle, deadline - time.monotonic())[0] == old:
            time.sleep(0.1)  # the old process still answers until the kill lands
        self.actor_lost(actor, weights, version, why=f"its env raised {why}")

    def actor_lost(self, actor: int, weights: Any, version: int, why: str = "") -> None:
        """A block of ``actor`` failed: restart it (once per new process: its other block in
        flight fails too) and send it ``weights``, or give it up when Ray no longer
        restarts it.

        Args:
            actor: The actor's index.
            weights: The object reference of the learner's weights.
            version: Their update count.
            why: What made it fail, when known (its env raised ...); for the event.

        Raises:
            ActorsDeadError: If every actor has died.
        """
        import ray

        if not self.alive[actor]:
            return
        handle = self.actor_handles[actor]
        pid, reason = ping(handle)
        if pid is not None and pid == self.actor_pids[actor]:
            return  # a late error of the death already handled
        cause = f"{why}; " if why else ""
        if pid is None:
            self.alive[actor] = False
            note = f"{cause}given up ({reason}); the others go on"
            self.events.append(
                ("actor_dead", {"actor": actor, "restarts": self.restarts[actor], "note": note})
            )
            if not any(self.alive):
                raise ActorsDeadError(f"{SOURCE_FAILED} (the last, actor {actor}: {note})")
            return
        self.actor_pids[actor] = pid
        self.restarts[actor] += 1
        self.incarnations[actor] += 1
        try:
            ray.get(handle.restart.remote(self.incarnations[actor]), timeout=START_TIMEOUT_S)
        except (ray.exceptions.RayActorError, ray.exceptions.GetTimeoutError):
            self.actor_lost(actor, weights, version, why)
            return
        handle.set_weights.remote(weights, version)
        note = f"{cause}its running episode is lost; restarted with new env seeds"
        self.events.append(
            (
                "actor_lost",
                {"actor": actor, "pid": pid, "restarts": self.restarts[actor], "note": note},
            )
        )

    def shard_lost(self, shard: int, transitions: int) -> bool:
        """A call to ``shard`` failed: report a restart once per new process, or give the
        shard up when Ray no longer restarts it.

        Args:
            shard: The shard's index.
            transitions: What it held, as last reported (lost with it).

        Returns:
            Whether this is a new loss (False: a late error of one reported already).

        Raises:
            RuntimeError: If every shard has died.
        """
        if not self.shard_alive[shard]:
            return False
        pid, why = ping(self.shard_handles[shard])
        if pid is not None and pid == self.shard_pids[shard]:
            return False  # a late error of the death already reported
        if pid is None:
            self.shard_alive[shard] = False
            note = f"given up ({why}); its actors send elsewhere"
            self.events.append(
                ("shard_dead", {"shard": shard, "transitions_lost": transitions, "note": note})
            )
            if not any(self.shard_alive):
                raise RuntimeError("every replay shard of the distributed run died")
            return True
        self.shard_pids[shard] = pid
        self.events.append(
            (
                "shard_lost",
                {"shard": shard, "pid": pid, "transitions_lost": transitions,
                 "note": "restarted empty"},
            )
        )  # fmt: skip
        return True

    def kill(self) -> None:
        """Stop every actor and shard process (Ray restarts none of them)."""
        import ray

        if ray.is_initialized():
            for handle in [*self.actor_handles, *self.shard_handles]:
                ray.kill(handle, no_restart=True)
