"""The whole run's config: every section, checked together, read from and written to JSON."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Annotated, Any

from dqnlib import registry
from dqnlib.config.base import ConfigError, PartSpec, check
from dqnlib.config.fields import Ge, NonEmpty, Within, check_fields
from dqnlib.config.learning import (
    AgentConfig,
    ExplorationConfig,
    NetworkConfig,
    ReplayConfig,
    ReturnsConfig,
    SequenceConfig,
)
from dqnlib.config.offline import OfflineConfig, check_offline
from dqnlib.config.parse import from_dict, merge, migrate
from dqnlib.config.running import (
    CheckpointConfig,
    DistributedConfig,
    DivergenceConfig,
    EarlyStopConfig,
    EvalConfig,
    TrainConfig,
)

MAX_SEED = 2**31 - 1
"""The largest seed: seeds derived from it (+ 1,000,000 for evaluation, + 10,000 per evaluation
round, + 100 per replay part) must fit the 32-bit seeds some environments take."""


@dataclass
class Config:
    """Everything a training run needs; saved as ``config.json`` in the run directory."""

    env_id: Annotated[str, NonEmpty()] = "CartPole-v1"
    """A registered gymnasium environment id."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for every env made from ``env_id`` (training and evaluation), e.g.
    ``{"reward_scale": 0.01}`` for ``dqnlib/Pick-v1`` or ``{"max_episode_steps": 300}``."""
    seed: Annotated[int, Within(0, MAX_SEED)] = 0
    """Seed of every random part (envs, networks, replay, exploration, and torch's generator,
    which noisy layers, IQN's fractions and PQN's shuffles draw from)."""
    device: str = "cpu"
    """Torch device."""
    torch_threads: Annotated[int | None, Ge(1)] = 1
    """Torch intra-op threads, set for the whole process by ``build_trainer`` (1 suits small
    networks on a CPU: more threads spin on tiny ops), and as many for numpy's BLAS (the
    numpy acting path's matmuls, which a second BLAS thread slows beside another busy core;
    ``benchmarks/acting.py`` measures acting); null keeps both libraries' defaults."""
    flush_denormal: bool = True
    """Flush denormal floats to zero on the CPU, set for the whole process by ``build_trainer``.
    Adam's second-moment estimates of tiny gradients fall into the denormal range, where CPU
    arithmetic is many times slower (``benchmarks/update_throughput.py`` has the floors with
    and without flushing). False leaves the process as it is."""
    network: NetworkConfig | PartSpec = field(default_factory=NetworkConfig)
    """The built-in Q-network's settings, or ``{"name": ..., "args": {...}}`` for a network
    factory registered with ``dqnlib.register("network", ...)``."""
    agent: AgentConfig = field(default_factory=AgentConfig)
    """The update rule, optimizer and target network."""
    returns: ReturnsConfig = field(default_factory=ReturnsConfig)
    """The discount and the n of the n-step returns."""
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """The replay memory."""
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    """Sequences for a recurrent network (DRQN, R2D2): length, overlap, burn-in, start state."""
    exploration: ExplorationConfig | PartSpec = field(default_factory=ExplorationConfig)
    """Built-in epsilon-greedy settings, or a registered exploration by name."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """The loop's schedule."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """Periodic greedy evaluation."""
    early_stop: EarlyStopConfig = field(default_factory=EarlyStopConfig)
    """Early stopping."""
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    """Periodic checkpoints."""
    divergence: DivergenceConfig = field(default_factory=DivergenceConfig)
    """The divergence guard."""
    distributed: DistributedConfig = field(default_factory=DistributedConfig)
    """Ape-X style actors, replay shards and a learner (``actors`` 0: one process)."""
    offline: OfflineConfig = field(default_factory=OfflineConfig)
    """Learning from a dataset (``dataset`` null: an online run)."""
    learner: PartSpec = field(default_factory=lambda: PartSpec("replay"))
    """How collected steps become updates: ``replay`` (updates from the replay on ``train``'s
    schedule), or ``rollout`` (PQN: args ``length`` 32 steps per env, ``epochs`` 2,
    ``minibatches`` 4, ``lam`` 0.65 for Q(lambda) returns; with ``agent.rule``
    ``lambda_return``, no replay memory and no target network)."""
    callbacks: list[PartSpec] = field(default_factory=list)
    """Extra callbacks by registered name (``dqnlib.register("callback", ...)``)."""
    imports: list[str] = field(default_factory=list)
    """Modules the run imported for its env and parts (``--import``): recorded, never imported
    because a file says so; ``eval`` and ``--resume`` need them passed again."""
    objects: dict[str, str] = field(default_factory=dict)
    """Parts passed to ``build_trainer`` as Python objects, by import path: the config alone
    does not rebuild them."""

    def validate(self) -> Config:
        """Check every field and section against its declaration, then the parts that only
        work together; ``ConfigError`` names the first bad key.

        Returns:
            This config.
        """
        check_fields(self, "")
        self._check_pairings()
        return self

    def _check_pairings(self) -> None:
        """The parts that only work together: what a registered rule requires (a
        distributional rule its head), PQN's rule and learner (parts of your own without
        ``requires`` are checked when they run)."""
        rule = self.agent.rule.name
        for key, needed in registry.requirements("rule", rule).items():
            section, _, name = key.partition(".")
            actual = getattr(getattr(self, section), name, None)  # None: a network of your own
            if actual is not None and actual != needed:
                raise ConfigError(
                    f"agent.rule {rule!r} needs {key} {needed!r} (as registered), got {actual!r}"
                )
        check(
            self.train.batch_size <= self.replay.capacity,
            "train.batch_size",
            f"<= replay.capacity ({self.replay.capacity})",
            self.train.batch_size,
        )
        check_offline(self)
        if self.offline.dataset is None:  # an offline run's replay is full before it starts
            self._check_first_update()
        if getattr(self.network, "recurrent", None) is not None:  # None: a network of your own
            check(
                not (self.distributed.actors and self.replay.partitions),
                "replay.partitions",
                "empty with network.recurrent and distributed actors (sequences are routed "
                "in the shards, which take no parts yet)",
                [p.name for p in self.replay.partitions],
            )
            check(
                self.learner.name == "replay",
                "learner",
                "'replay' with network.recurrent (sequences are learned from replay)",
                self.learner.name,
            )
        rollout, regression = self.learner.name == "rollout", rule == "lambda_return"
        if rollout != regression and self.learner.name in ("replay", "rollout"):
            raise ConfigError(
                "learner 'rollout' and agent.rule 'lambda_return' go together (PQN), got "
                f"learner {self.learner.name!r} with agent.rule {rule!r}"
            )
        if rollout:
            rc = self.replay
            check(
                self.returns.n_step == 1,
                "returns.n_step",
                "1 with learner 'rollout' (Q(lambda) returns span the rollout)",
                self.returns.n_step,
            )
            check(
                not rc.partitions,
                "replay.partitions",
                "empty with learner 'rollout' (no replay memory)",
                [p.name for p in rc.partitions],
            )
            check(
                rc.sampler.name == "uniform",
                "replay.sampler",
                "'uniform' with learner 'rollout' (each epoch uses every step once)",
                rc.sampler.name,
            )

    def _check_first_update(self) -> None:
        """The first update phase (at env step ``max(learning_starts, 1)``, after
        ``ceil(learning_starts / num_envs)`` vector steps) must find a transition in the
        replay: each env completes its first n-step window at vector step ``returns.n_step``
        (sooner only when an episode ends), so ``max(learning_starts, 1) > (n_step - 1) *
        num_envs``.
        Only for the one-process replay learner (a rollout ignores ``learning_starts``)."""
        if self.learner.name != "replay" or self.distributed.actors:
            return
        n, envs = self.returns.n_step, self.train.num_envs
        check(
            max(self.train.learning_starts, 1) > (n - 1) * envs,
            "train.learning_starts",
            f"> {(n - 1) * envs} with returns.n_step {n} and train.num_envs {envs} (the first "
            f"update needs a completed {n}-step transition: (n_step - 1) * num_envs steps first)",
            self.train.learning_starts,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (JSON-able)."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)


def config_from_dict(data: dict[str, Any]) -> Config:
    """Build and validate a ``Config`` from a (partial) nested dict; unknown keys are rejected.

    Keys of dqnlib 0.1.0 (``agent.target``, ``agent.loss``, ``replay.alpha`` ...) are read and
    rewritten to their place in 0.2 (``agent.rule.args.target`` ...).

    Args:
        data: A partial config as nested dicts (missing keys take the defaults).

    Returns:
        The validated config.

    Raises:
        ConfigError: If ``data`` is not a mapping, a key is unknown, or a value is invalid.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"a config must be a mapping (a JSON object), got {type(data).__name__}")
    full = merge(Config().to_dict(), migrate(data))
    config = from_dict(Config, full, "")
    return config.validate()
