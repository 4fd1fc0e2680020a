"""The whole run's config: every section, checked together, read from and written to JSON."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from dqnlib import registry
from dqnlib.config.base import ConfigError, PartSpec, check
from dqnlib.config.learning import (
    AgentConfig,
    ExplorationConfig,
    NetworkConfig,
    ReplayConfig,
)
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
    """Everything a training run needs; saved as ``config.json`` in the run directory.

    Args:
        env_id: A registered gymnasium environment id.
        env_kwargs: Keyword arguments of every env made.
        seed: The seed of every random part, in [0, ``MAX_SEED``].
        device: The torch device.
        torch_threads: Torch (and BLAS) threads; None: the libraries' defaults.
        flush_denormal: Whether to flush denormal floats to zero on the CPU.
        network: The built-in network's settings, or a registered network.
        agent: The update rule, optimizer and target network.
        replay: The replay memory.
        exploration: The epsilon-greedy settings, or a registered exploration.
        train: The loop's schedule.
        eval: Periodic evaluation.
        early_stop: Early stopping.
        checkpoint: Periodic checkpoints.
        divergence: The divergence guard.
        distributed: Ape-X actors, shards and learner.
        learner: "replay" or "rollout", with args.
        callbacks: Extra registered callbacks.
        imports: Modules the run imported (recorded only).
        objects: Parts given as objects, by import path (recorded only).
    """

    env_id: str = "CartPole-v1"
    """A registered gymnasium environment id."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for every env made from ``env_id`` (training and evaluation), e.g.
    ``{"reward_scale": 0.01}`` for ``dqnlib/Pick-v1`` or ``{"max_episode_steps": 300}``."""
    seed: int = 0
    """Seed of every random part (envs, networks, replay, exploration, and torch's generator,
    which noisy layers, IQN's fractions and PQN's shuffles draw from)."""
    device: str = "cpu"
    """Torch device."""
    torch_threads: int | None = 1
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
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    exploration: ExplorationConfig | PartSpec = field(default_factory=ExplorationConfig)
    """Built-in epsilon-greedy settings, or a registered exploration by name."""
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    early_stop: EarlyStopConfig = field(default_factory=EarlyStopConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    divergence: DivergenceConfig = field(default_factory=DivergenceConfig)
    distributed: DistributedConfig = field(default_factory=DistributedConfig)
    """Ape-X style actors, replay shards and a learner (``actors`` 0: one process)."""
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
        """Check every field; raise ``ConfigError`` naming the first bad one."""
        check(bool(self.env_id), "env_id", "a non-empty environment id", self.env_id)
        allowed = f"in [0, {MAX_SEED}] (the seeds derived from it, e.g. + 1,000,000 for evaluation)"
        check(0 <= self.seed <= MAX_SEED, "seed", allowed, self.seed)
        threads = self.torch_threads
        check(threads is None or threads >= 1, "torch_threads", ">= 1 or null", threads)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if dataclasses.is_dataclass(value):
                value.validate(f.name)
        for i, spec in enumerate(self.callbacks):
            spec.validate(f"callbacks[{i}]")
        self.learner.validate("learner")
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
        rollout, regression = self.learner.name == "rollout", rule == "lambda_return"
        if rollout != regression and self.learner.name in ("replay", "rollout"):
            raise ConfigError(
                "learner 'rollout' and agent.rule 'lambda_return' go together (PQN), got "
                f"learner {self.learner.name!r} with agent.rule {rule!r}"
            )
        if rollout:
            rc = self.replay
            check(rc.n_step == 1, "replay.n_step", "1 with learner 'rollout' (Q(lambda) returns "
                  "span the rollout)", rc.n_step)  # fmt: skip
            check(not rc.partitions, "replay.partitions", "empty with learner 'rollout' (no "
                  "replay memory)", [p.name for p in rc.partitions])  # fmt: skip
            check(rc.sampler.name == "uniform", "replay.sampler", "'uniform' with learner "
                  "'rollout' (each epoch uses every step once)", rc.sampler.name)  # fmt: skip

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
