"""The sections that say how a run goes: the loop's schedule, evaluation, early stopping,
checkpoints, the divergence guard and the distributed layout."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from dqnlib.config.base import check


@dataclass
class TrainConfig:
    """The training loop's schedule: after ``learning_starts`` env steps, ``gradient_steps``
    updates every ``train_every`` env steps (the replay learner's schedule; a rollout learner
    follows its own).

    Args:
        total_steps: Env steps to train for, summed over the parallel envs.
        num_envs: Parallel environments.
        vector: How the envs run: "auto", "sync", "async" or "envpool".
        learning_starts: Env steps of pure collection before the first update.
        train_every: Env steps between update phases.
        gradient_steps: Gradient steps per update phase.
        log_every_updates: Gradient steps between logged updates (updates.csv rows, divergence
            checks).
        nonfinite: "raise" or "drop" on a NaN/inf reward or observation.

    Raises:
        ConfigError: If a value is out of range.
    """

    total_steps: int = 50_000
    """Env steps to train for (summed over parallel envs)."""
    num_envs: int = 1
    """Parallel environments (gymnasium.vector)."""
    vector: Literal["auto", "sync", "async", "envpool"] = "auto"
    """How the ``num_envs`` envs run: ``sync`` steps them in the training process
    (``SyncVectorEnv``), ``async`` one worker process each (``AsyncVectorEnv``, started with
    spawn): for slow envs such as MuJoCo's, on more than one core; ``envpool`` in EnvPool's
    C++ thread pool (the ``envpool`` extra; its own ids, e.g. ``Pong-v5``; no exact resume);
    ``auto`` the faster of sync and async in the vector benchmark for the env
    (``dqnlib.envs.make.default_vector``: async for Atari from 8 envs, else sync), written
    to config.json as the backend it chose."""
    learning_starts: int = 1_000
    """Env steps of pure collection before the first update."""
    train_every: int = 1
    """Env steps between update phases."""
    gradient_steps: int = 1
    """Gradient steps per update phase."""
    log_every_updates: int = 100
    """Write a row to updates.csv (and check for divergence) every this many gradient steps."""
    nonfinite: Literal["raise", "drop"] = "raise"
    """A NaN/inf reward or observation from the env: stop with an error naming the env step
    and field, or drop the transition (counted in episodes.csv's ``dropped``)."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "train") -> None:
        """Check every field.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is out of range.
        """
        for name in ("total_steps", "num_envs", "train_every", "gradient_steps"):
            check(getattr(self, name) >= 1, f"{prefix}.{name}", ">= 1", getattr(self, name))
        check(self.log_every_updates >= 1, f"{prefix}.log_every_updates", ">= 1",
              self.log_every_updates)  # fmt: skip
        check(self.learning_starts >= 0, f"{prefix}.learning_starts", ">= 0", self.learning_starts)
        check(self.nonfinite in ("raise", "drop"), f"{prefix}.nonfinite", "'raise' or 'drop'",
              self.nonfinite)  # fmt: skip
        check(self.vector in ("auto", "sync", "async", "envpool"), f"{prefix}.vector",
              "'auto', 'sync', 'async' or 'envpool'", self.vector)  # fmt: skip


@dataclass
class EvalConfig:
    """Periodic greedy evaluation on a separate environment.

    Args:
        every_steps: Env steps between evaluations; 0 disables them.
        episodes: Episodes per evaluation.
        frozen_backoff: The interval's growth factor while learning is frozen (>= 1).
        keep_best: Whether a run without early stopping keeps its best evaluated networks.
    """

    every_steps: int = 1_000
    """Env steps between evaluations; 0 disables evaluation."""
    episodes: int = 10
    """Episodes per evaluation."""
    frozen_backoff: float = 2.0
    """While learning is frozen (``early_stop.action="freeze"``), each interval between
    evaluations is this many times the one before: the policy cannot change, so it is
    checked on new episodes less and less often (1.0: every ``every_steps`` all along)."""
    keep_best: bool = True
    """When ``early_stop.threshold`` is null (nothing keeps a solved policy): the networks of
    the best finite greedy evaluation go to ``model_best.pt`` as they are evaluated (never
    those of a run the divergence guard stopped), so a policy that solves the task and then
    collapses is still handed over; ``model.pt`` stays the final networks."""

    def validate(self, prefix: str = "eval") -> None:
        """Check every field.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is invalid.
        """
        check(self.every_steps >= 0, f"{prefix}.every_steps", ">= 0", self.every_steps)
        check(self.episodes >= 1, f"{prefix}.episodes", ">= 1", self.episodes)
        check(self.frozen_backoff >= 1, f"{prefix}.frozen_backoff", ">= 1",
              self.frozen_backoff)  # fmt: skip


@dataclass
class EarlyStopConfig:
    """The thesis' optimal policy extraction: stop once a score is reached K times in a row.

    Args:
        threshold: The score to reach; None disables early stopping.
        times_in_a_row: Consecutive scores >= threshold that trigger it.
        source: "train" (training episode returns) or "eval" (evaluation means).
        action: "stop" (end training) or "freeze" (stop learning, keep acting).
    """

    threshold: float | None = None
    """Score to reach; None disables early stopping."""
    times_in_a_row: int = 5
    """How many consecutive scores >= threshold trigger it."""
    source: Literal["train", "eval"] = "train"
    """Count training episode returns or greedy evaluation means."""
    action: Literal["stop", "freeze"] = "stop"
    """``stop`` ends training; ``freeze`` stops learning but keeps acting (and evaluating)."""

    def validate(self, prefix: str = "early_stop") -> None:
        """Check every field.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is out of range.
        """
        check(self.times_in_a_row >= 1, f"{prefix}.times_in_a_row", ">= 1", self.times_in_a_row)
        check(self.source in ("train", "eval"), f"{prefix}.source", "'train' or 'eval'",
              self.source)  # fmt: skip
        check(self.action in ("stop", "freeze"), f"{prefix}.action", "'stop' or 'freeze'",
              self.action)  # fmt: skip


@dataclass
class CheckpointConfig:
    """Periodic checkpoints in ``<run_dir>/checkpoints`` (see ``dqnlib train --resume``).

    Args:
        every_steps: Env steps between checkpoints; 0 disables them.
        keep: The newest checkpoints kept (>= 1).
    """

    every_steps: int = 10_000
    """Env steps between checkpoints; 0 disables them."""
    keep: int = 3
    """How many of the newest checkpoints are kept."""

    def validate(self, prefix: str = "checkpoint") -> None:
        """Check every field.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is invalid.
        """
        check(self.every_steps >= 0, f"{prefix}.every_steps", ">= 0", self.every_steps)
        check(self.keep >= 1, f"{prefix}.keep", ">= 1", self.keep)


@dataclass
class DivergenceConfig:
    """The divergence guard: non-finite values, or |Q| beyond margin * r_max / (1 - gamma).

    Args:
        action: "off", "stop" or "rollback".
        margin: The |Q| bound's factor over r_max / (1 - gamma) (>= 1).
        reward_bound: r_max (> 0); None: a robust scale of the rewards seen.
        patience: Consecutive logged updates over the bound that count as divergence.
        lr_factor: The learning rate's factor on each rollback, in (0, 1).
        max_rollbacks: Rollbacks before the run stops (>= 0).
    """

    action: Literal["off", "stop", "rollback"] = "stop"
    """What to do on divergence: nothing, stop the run, or roll back and lower the rate."""
    margin: float = 2.0
    """|Q| bound = margin * r_max / (1 - gamma)."""
    reward_bound: float | None = None
    """r_max; null: a robust scale of the rewards seen (the 0.99 quantile of the non-zero
    per-step largest |reward| over the last 10,000 such steps; outliers 100x above it are
    reported in events.csv)."""
    patience: int = 3
    """Consecutive logged updates over the bound that count as divergence."""
    lr_factor: float = 0.5
    """On rollback the learning rate is multiplied by this."""
    max_rollbacks: int = 5
    """After this many rollbacks the run stops."""

    def validate(self, prefix: str = "divergence") -> None:
        """Check every field.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is out of range.
        """
        check(self.action in ("off", "stop", "rollback"), f"{prefix}.action",
              "'off', 'stop' or 'rollback'", self.action)  # fmt: skip
        check(math.isfinite(self.margin) and self.margin >= 1, f"{prefix}.margin", ">= 1",
              self.margin)  # fmt: skip
        rb = self.reward_bound
        check(rb is None or (math.isfinite(rb) and rb > 0), f"{prefix}.reward_bound",
              "> 0 or null", rb)  # fmt: skip
        check(self.patience >= 1, f"{prefix}.patience", ">= 1", self.patience)
        check(0 < self.lr_factor < 1, f"{prefix}.lr_factor", "in (0, 1)", self.lr_factor)
        check(self.max_rollbacks >= 0, f"{prefix}.max_rollbacks", ">= 0", self.max_rollbacks)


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
