"""The sections that say how a run goes: the loop's schedule, evaluation, early stopping,
checkpoints, the divergence guard and the distributed layout. Each field is declared once
(``dqnlib.config.fields``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from dqnlib.config.base import check
from dqnlib.config.fields import Ge, Gt, NonEmpty, Section, Within, check_fields


@dataclass
class TrainConfig(Section, key="train"):
    """The training loop's schedule: after ``learning_starts`` env steps, ``gradient_steps``
    updates of ``batch_size`` transitions every ``train_every`` env steps (the replay update
    schedule's; a rollout schedule follows its own)."""

    total_steps: Annotated[int, Ge(1)] = 50_000
    """Env steps to train for (summed over parallel envs)."""
    num_envs: Annotated[int, Ge(1)] = 1
    """Parallel environments (gymnasium.vector)."""
    vector: Literal["auto", "sync", "async", "envpool"] = "auto"
    """How the ``num_envs`` envs run: ``sync`` steps them in the training process
    (``SyncVectorEnv``), ``async`` one worker process each (``AsyncVectorEnv``, started with
    spawn): for slow envs such as MuJoCo's, on more than one core; ``envpool`` in EnvPool's
    C++ thread pool (the ``envpool`` extra; its own ids, e.g. ``Pong-v5``; no exact resume);
    ``auto`` the faster of sync and async in the vector benchmark for the env
    (``dqnlib.envs.make.default_vector``: async for Atari from 8 envs, else sync), written
    to config.json as the backend it chose."""
    learning_starts: Annotated[int, Ge(0)] = 1_000
    """Env steps of pure collection before the first update."""
    train_every: Annotated[int, Ge(1)] = 1
    """Env steps between update phases."""
    gradient_steps: Annotated[int, Ge(1)] = 1
    """Gradient steps per update phase."""
    batch_size: Annotated[int, Gt(0)] = 64
    """Transitions sampled from the replay per gradient step (at most ``replay.capacity``);
    sequences, with a recurrent network (``network.recurrent``)."""
    log_every_updates: Annotated[int, Ge(1)] = 100
    """Write a row to updates.csv (and check for divergence) every this many gradient steps."""
    nonfinite: Literal["raise", "drop"] = "raise"
    """A NaN/inf reward or observation from the env: stop with an error naming the env step
    and field, or drop the transition (counted in episodes.csv's ``dropped``)."""

    def __post_init__(self) -> None:
        self.validate()


@dataclass
class EvalConfig(Section, key="eval"):
    """Periodic greedy evaluation on a separate environment."""

    every_steps: Annotated[int, Ge(0)] = 1_000
    """Env steps between evaluations; 0 disables evaluation."""
    episodes: Annotated[int, Ge(1)] = 10
    """Episodes per evaluation."""
    frozen_backoff: Annotated[float, Ge(1)] = 2.0
    """While learning is frozen (``early_stop.action="freeze"``), each interval between
    evaluations is this many times the one before: the policy cannot change, so it is
    checked on new episodes less and less often (1.0: every ``every_steps`` all along)."""
    keep_best: bool = True
    """When ``early_stop.threshold`` is null (nothing keeps a solved policy): the networks of
    the best finite greedy evaluation go to ``model_best.pt`` as they are evaluated (never
    those of a run the divergence guard stopped), so a policy that solves the task and then
    collapses is still handed over; ``model.pt`` stays the final networks."""


@dataclass
class EarlyStopConfig(Section, key="early_stop"):
    """The thesis' optimal policy extraction: stop once a score is reached K times in a row."""

    threshold: float | None = None
    """Score to reach; None disables early stopping."""
    times_in_a_row: Annotated[int, Ge(1)] = 5
    """How many consecutive scores >= threshold trigger it."""
    source: Literal["train", "eval"] = "train"
    """Count training episode returns or greedy evaluation means."""
    action: Literal["stop", "freeze"] = "stop"
    """``stop`` ends training; ``freeze`` stops learning but keeps acting (and evaluating)."""


@dataclass
class CheckpointConfig(Section, key="checkpoint"):
    """Periodic checkpoints in ``<run_dir>/checkpoints`` (see ``dqnlib train --resume``)."""

    every_steps: Annotated[int, Ge(0)] = 10_000
    """Env steps between checkpoints; 0 disables them."""
    keep: Annotated[int, Ge(1)] = 3
    """How many of the newest checkpoints are kept."""


@dataclass
class DivergenceConfig(Section, key="divergence"):
    """The divergence guard: non-finite values, or |Q| beyond margin * r_max / (1 - gamma)."""

    action: Literal["off", "stop", "rollback"] = "stop"
    """What to do on divergence: nothing, stop the run, or roll back and lower the rate."""
    margin: Annotated[float, Ge(1)] = 2.0
    """|Q| bound = margin * r_max / (1 - gamma)."""
    reward_bound: Annotated[float | None, Gt(0)] = None
    """r_max; null: a robust scale of the rewards seen (the 0.99 quantile of the non-zero
    per-step largest |reward| over the last 10,000 such steps). Reported in events.csv either
    way: a reward above 2**24 (absurd, from the first step) and one 10,000x the largest of
    that window (an outlier)."""
    patience: Annotated[int, Ge(1)] = 3
    """Consecutive logged updates over the bound that count as divergence."""
    lr_factor: Annotated[float, Within(0, 1, "()")] = 0.5
    """On rollback the learning rate is multiplied by this."""
    max_rollbacks: Annotated[int, Ge(0)] = 5
    """After this many rollbacks the run stops."""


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
    """Actors, replay shards and a learner (``dqnlib.distributed``)."""

    actors: Annotated[int, Ge(0)] = 0
    """Actors, each stepping its own vector env; 0: a single-process run (no actors)."""
    backend: Literal["sync", "ray"] = "sync"
    """``ray``: actors and replay shards as Ray actors in their own processes, the learner
    in this one, all running at once (``pip install dqnlib[distributed]``); ``sync``: all
    of them in this process, stepped in turn (exact, for tests and debugging)."""
    address: Annotated[str | None, NonEmpty()] = None
    """Ray only: None starts a local Ray for the run (shut down after it); ``auto`` or a
    ``ray://host:port`` URL joins a running cluster."""
    envs_per_actor: Annotated[int, Ge(1)] = 1
    """Envs in each actor's vector env."""
    shards: Annotated[int, Ge(1)] = 1
    """Replay shards; actor i sends to shard ``i % shards``."""
    send_block: Annotated[int, Ge(1)] = 50
    """Transitions an actor gathers before it sends them (with their priorities; a block
    also ends at an episode's end on Ray)."""
    weight_sync_period: Annotated[int, Ge(1)] = 100
    """Learner updates between two weight publications to the actors."""
    replay_ratio: Annotated[float | None, Gt(0)] = None
    """Learner updates per env step; None: ``train.gradient_steps / train.train_every``."""
    max_lead: Annotated[int | None, Ge(1)] = None
    """Env steps the actors may run ahead of the replay ratio (and the learner behind it)
    before the other side waits; None: ``2 * actors * send_block``."""
    epsilon_base: Annotated[float, Within(0, 1, "(]")] = 0.4
    """Actor i of N explores with ``epsilon_base ** (1 + epsilon_alpha * i / (N - 1))``."""
    epsilon_alpha: Annotated[float, Ge(0)] = 7.0
    """See ``epsilon_base``."""
    compress: Literal["auto", "lz4", "none"] = "auto"
    """How blocks travel to the shards: ``lz4`` compresses the observation arrays, ``none``
    sends them as they are, ``auto`` compresses uint8 (pixel) observations when lz4 is
    installed."""
    max_restarts: Annotated[int, Ge(-1)] = 3
    """Ray only: times a dead actor or shard process is restarted (an actor loses its
    running episode, a shard its transitions, each reported as an event); -1: always."""
    throughput_every_s: Annotated[float, Ge(0)] = 10.0
    """Seconds between two rows of throughput.csv (0: no throughput log)."""

    def validate(self, prefix: str = "distributed") -> None:
        """Check every field against its declaration, and that only Ray takes an address.

        Args:
            prefix: The section's key in the messages.

        Raises:
            ConfigError: Naming the first bad key.
        """
        check_fields(self, prefix)
        check(
            self.address is None or self.backend == "ray",
            f"{prefix}.address",
            "null unless distributed.backend is 'ray'",
            self.address,
        )

    def epsilons(self) -> list[float]:
        """Each actor's epsilon."""
        return actor_epsilons(self.actors, self.epsilon_base, self.epsilon_alpha)

    def lead(self) -> int:
        """The backpressure slack in env steps."""
        return self.max_lead if self.max_lead is not None else 2 * self.actors * self.send_block
