"""Settings of a distributed (Ape-X style) run and the per-actor exploration rule."""

from __future__ import annotations

import math
from dataclasses import dataclass

from dqnlib.settings import check


def actor_epsilons(actors: int, base: float = 0.4, alpha: float = 7.0) -> list[float]:
    """Actor i of N explores with ``base ** (1 + alpha * i / (N - 1))`` (Horgan et al. 2018);
    a single actor with ``base``.

    Args:
        actors: The number of actors N (>= 1).
        base: Actor 0's epsilon (a single actor's).
        alpha: How much lower the last actor's is: ``base ** (1 + alpha)``.

    Returns:
        Each actor's epsilon, actor 0's first (decreasing for ``alpha`` > 0).

    Raises:
        ValueError: If ``actors`` < 1.
    """
    if actors < 1:
        raise ValueError(f"actors must be >= 1, got {actors}")
    if actors == 1:
        return [base]
    return [base ** (1 + alpha * i / (actors - 1)) for i in range(actors)]


@dataclass
class DistributedConfig:
    """Actors, replay shards and a learner (``dqnlib.distributed``).

    Args:
        actors: Actors, each stepping its own vector env; 0: a single-process run.
        backend: "sync" (every part in this process, in turn) or "ray" (actors and shards in
            processes of their own, the learner in this one).
        address: Ray only: None starts a local Ray; "auto" or a ray:// URL joins a cluster.
        envs_per_actor: Envs in each actor's vector env.
        shards: Replay shards; actor i sends to shard ``i % shards``.
        send_block: Transitions an actor gathers before it sends them.
        weight_sync_period: Learner updates between two weight publications to the actors.
        replay_ratio: Learner updates per env step; None: the single-process trainer's,
            ``train.gradient_steps / train.train_every``.
        max_lead: Env steps the actors may run ahead of the learner's updates before they wait;
            None: ``2 * actors * send_block``.
        epsilon_base: Actor 0's epsilon; actor i of N explores with it to the power
            ``1 + epsilon_alpha * i / (N - 1)`` (a single actor with ``epsilon_base``).
        epsilon_alpha: The spread of the actors' epsilons (see ``epsilon_base``).
        compress: How blocks travel to the shards: "auto", "lz4" or "none".
        max_restarts: Ray only: times a dead actor or shard process is restarted; -1: always.
        throughput_every_s: Seconds between two rows of throughput.csv; 0: no throughput log.
    """

    actors: int = 0
    """Actors, each stepping its own vector env; 0: a single-process run (no actors)."""
    backend: str = "sync"
    """``ray``: actors and replay shards as Ray actors in their own processes, the learner
    in this one, all running at once (``pip install dqnlib[distributed]``); ``sync``: all
    of them in this process, stepped in turn (exact, for tests and debugging)."""
    address: str | None = None
    """Ray only: None starts a local Ray for the run (shut down after it); ``auto`` or a
    ``ray://host:port`` URL joins a running cluster."""
    envs_per_actor: int = 1
    """Envs in each actor's vector env."""
    shards: int = 1
    """Replay shards; actor i sends to shard ``i % shards``."""
    send_block: int = 50
    """Transitions an actor gathers before it sends them (with their priorities)."""
    weight_sync_period: int = 100
    """Learner updates between two weight publications to the actors."""
    replay_ratio: float | None = None
    """Learner updates per env step; None: ``train.gradient_steps / train.train_every``."""
    max_lead: int | None = None
    """Env steps the actors may run ahead of the replay ratio (and the learner behind it)
    before the other side waits; None: ``2 * actors * send_block``."""
    epsilon_base: float = 0.4
    """Actor i of N explores with ``epsilon_base ** (1 + epsilon_alpha * i / (N - 1))``."""
    epsilon_alpha: float = 7.0
    """See ``epsilon_base``."""
    compress: str = "auto"
    """How blocks travel to the shards: ``lz4`` compresses the observation arrays, ``none``
    sends them as they are, ``auto`` compresses uint8 (pixel) observations when lz4 is
    installed."""
    max_restarts: int = 3
    """Ray only: times a dead actor or shard process is restarted (an actor loses its
    running episode, a shard its transitions, each reported as an event); -1: always."""
    throughput_every_s: float = 10.0
    """Seconds between two rows of throughput.csv (0: no throughput log)."""

    def validate(self, prefix: str = "distributed") -> None:
        """Check every field; ``ConfigError`` names the first bad one.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a field is invalid.
        """
        check(
            type(self.actors) is int and self.actors >= 0,
            f"{prefix}.actors",
            "an int >= 0 (0: a single-process run)",
            self.actors,
        )
        check(self.backend in ("sync", "ray"), f"{prefix}.backend", "'sync' or 'ray'", self.backend)
        check(
            self.address is None or (isinstance(self.address, str) and self.address != ""),
            f"{prefix}.address",
            "null (a local Ray), 'auto' or a ray:// URL",
            self.address,
        )
        check(
            self.address is None or self.backend == "ray",
            f"{prefix}.address",
            "null unless distributed.backend is 'ray'",
            self.address,
        )
        check(
            self.compress in ("auto", "lz4", "none"),
            f"{prefix}.compress",
            "'auto', 'lz4' or 'none'",
            self.compress,
        )
        check(
            type(self.max_restarts) is int and self.max_restarts >= -1,
            f"{prefix}.max_restarts",
            "an int >= -1",
            self.max_restarts,
        )
        every = self.throughput_every_s
        check(
            isinstance(every, int | float) and math.isfinite(every) and every >= 0,
            f"{prefix}.throughput_every_s",
            "a finite number >= 0",
            every,
        )
        for name in ("envs_per_actor", "shards", "send_block", "weight_sync_period"):
            value = getattr(self, name)
            check(type(value) is int and value >= 1, f"{prefix}.{name}", "an int >= 1", value)
        ratio = self.replay_ratio
        check(
            ratio is None or (math.isfinite(ratio) and ratio > 0),
            f"{prefix}.replay_ratio",
            "a finite number > 0 or null",
            ratio,
        )
        lead = self.max_lead
        check(
            lead is None or (type(lead) is int and lead >= 1),
            f"{prefix}.max_lead",
            "an int >= 1 or null",
            lead,
        )
        check(0 < self.epsilon_base <= 1, f"{prefix}.epsilon_base", "in (0, 1]", self.epsilon_base)
        check(self.epsilon_alpha >= 0, f"{prefix}.epsilon_alpha", ">= 0", self.epsilon_alpha)

    def epsilons(self) -> list[float]:
        """Each actor's epsilon."""
        return actor_epsilons(self.actors, self.epsilon_base, self.epsilon_alpha)

    def lead(self) -> int:
        """The backpressure slack in env steps."""
        return self.max_lead if self.max_lead is not None else 2 * self.actors * self.send_block
