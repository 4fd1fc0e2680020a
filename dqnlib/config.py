"""Typed, validated configuration: dataclasses built from nested dicts and ``key=value``."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal


class ConfigError(ValueError):
    """A configuration value or key is invalid; the message names the key."""


def _check(ok: bool, key: str, allowed: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{key} must be {allowed}, got {value!r}")


@dataclass
class NetworkConfig:
    """The Q-network: torso + head."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Hidden layer sizes of the MLP torso (ignored for CNN torsos)."""
    dueling: bool = False
    """Use the dueling head Q = V + (A - agg_a A)."""
    dueling_aggregator: Literal["mean", "max"] = "mean"
    """How the dueling head centres the advantages."""
    torso: Literal["auto", "mlp", "nature", "small"] = "auto"
    """Torso kind; ``auto`` picks an MLP for vectors and a CNN for images."""
    input_scale: tuple[float, ...] | Literal["bounds"] | None = None
    """MLP torso: multiply the observation features by these fixed factors (one per feature,
    or one for all) before the first layer; ``bounds``: 1 / max(|low|, |high|) of each
    feature with finite bounds in the observation space (1 for the others); null: unscaled."""

    def validate(self, prefix: str = "network") -> None:
        _check(
            len(self.hidden_sizes) > 0 and all(h > 0 for h in self.hidden_sizes),
            f"{prefix}.hidden_sizes",
            "a non-empty list of positive ints",
            self.hidden_sizes,
        )
        scale = self.input_scale
        _check(
            scale is None
            or scale == "bounds"
            or (len(scale) > 0 and all(math.isfinite(v) and v > 0 for v in scale)),
            f"{prefix}.input_scale",
            "null, 'bounds' or a non-empty list of finite numbers > 0",
            scale,
        )


@dataclass
class PartitionConfig:
    """One small partition of the thesis' partitioned memory."""

    name: str = "failure"
    """Partition name (used in logs: fill levels)."""
    capacity: int = 10_000
    """How many transitions the partition holds."""
    share: int | float = 0.1
    """Items of every batch taken from it: an int count (>= 1) or a fraction in (0, 1)."""
    route: str = "terminated"
    """Which transitions go here: ``terminated``, ``flag:NAME`` (``flag:life_lost``) or ``key``."""
    key: str | None = None
    """With ``route=key``: the partition key (e.g. a start mode) routed here."""

    def validate(self, prefix: str) -> None:
        _check(self.capacity > 0, f"{prefix}.capacity", "> 0", self.capacity)
        _check(self.share > 0, f"{prefix}.share", "> 0 (a count or a fraction)", self.share)
        _check(
            self.route in ("terminated", "key") or self.route.startswith("flag:"),
            f"{prefix}.route",
            "'terminated', 'key' or 'flag:NAME'",
            self.route,
        )
        _check(
            self.route != "key" or self.key is not None,
            f"{prefix}.key",
            "set when route is 'key'",
            self.key,
        )


@dataclass
class ReplayConfig:
    """Experience replay: storage size, batch, n-step, sampler and partitions."""

    capacity: int = 100_000
    """Transitions held by the main partition."""
    batch_size: int = 64
    """Transitions per gradient step."""
    n_step: int = 1
    """n of the n-step return."""
    sampler: Literal["uniform", "prioritized"] = "uniform"
    """How each partition samples: uniformly or by priority (Schaul et al. 2016)."""
    alpha: float = 0.6
    """Prioritized: priority exponent."""
    beta_start: float = 0.4
    """Prioritized: importance-weight exponent at step 0 ..."""
    beta_end: float = 1.0
    """... annealed linearly to this value ..."""
    beta_steps: int = 100_000
    """... over this many env steps."""
    priority_eps: float = 1e-6
    """Prioritized: added to |TD error|."""
    partitions: list[PartitionConfig] = field(default_factory=list)
    """Small partitions, each with its share of every batch (the thesis' partitioned memory)."""
    key_info: str = "start_mode"
    """Info field read at each episode start as the partition key of ``route=key`` partitions."""
    main_key: str = "main"
    """The key whose transitions go to the main memory (e.g. the ``far`` start mode)."""
    frame_storage: bool | None = None
    """Keep each frame of stacked-frame observations once (``FrameStorage``, ~1 frame per
    transition instead of 2 x stack); null: on for uint8 observations whose first axis is a
    frame stack (strictly the smallest, e.g. (4, 84, 84)), off otherwise."""

    def validate(self, prefix: str = "replay") -> None:
        _check(self.capacity > 0, f"{prefix}.capacity", "> 0", self.capacity)
        _check(self.batch_size > 0, f"{prefix}.batch_size", "> 0", self.batch_size)
        _check(self.n_step >= 1, f"{prefix}.n_step", ">= 1", self.n_step)
        _check(0 <= self.alpha <= 1, f"{prefix}.alpha", "in [0, 1]", self.alpha)
        _check(0 <= self.beta_start <= 1, f"{prefix}.beta_start", "in [0, 1]", self.beta_start)
        _check(0 <= self.beta_end <= 1, f"{prefix}.beta_end", "in [0, 1]", self.beta_end)
        _check(self.beta_steps > 0, f"{prefix}.beta_steps", "> 0", self.beta_steps)
        _check(self.priority_eps > 0, f"{prefix}.priority_eps", "> 0", self.priority_eps)
        names = [p.name for p in self.partitions]
        _check(len(set(names)) == len(names), f"{prefix}.partitions", "uniquely named", names)
        for i, part in enumerate(self.partitions):
            part.validate(f"{prefix}.partitions[{i}]")


@dataclass
class ExplorationConfig:
    """epsilon-greedy with a linear decay to a floor, and optional fully random episodes."""

    eps_start: float = 1.0
    """epsilon at step 0."""
    eps_end: float = 0.05
    """epsilon floor, reached after ``eps_steps``."""
    eps_steps: int = 10_000
    """Env steps of the linear decay."""
    random_episode_every: int | None = None
    """Every k-th episode is played fully at random (the thesis uses k = 25); None: never."""

    def validate(self, prefix: str = "exploration") -> None:
        _check(0 <= self.eps_start <= 1, f"{prefix}.eps_start", "in [0, 1]", self.eps_start)
        _check(0 <= self.eps_end <= 1, f"{prefix}.eps_end", "in [0, 1]", self.eps_end)
        _check(self.eps_steps > 0, f"{prefix}.eps_steps", "> 0", self.eps_steps)
        k = self.random_episode_every
        _check(k is None or k >= 1, f"{prefix}.random_episode_every", ">= 1 or null", k)


@dataclass
class AgentConfig:
    """The update rule: target, loss, optimizer and target-network schedule."""

    target: Literal["dqn", "double"] = "double"
    """Target rule: DQN's max or Double DQN's online argmax evaluated by the target network."""
    loss: Literal["huber", "mse"] = "huber"
    """TD loss."""
    gamma: float = 0.99
    """Discount factor."""
    lr: float = 1e-3
    """Adam learning rate."""
    adam_eps: float = 1e-8
    """Adam epsilon."""
    fused_adam: bool = True
    """Use torch's fused Adam kernel (one kernel for all parameters; faster on CPU and GPU)."""
    grad_clip_norm: float | None = 10.0
    """Clip the gradient norm to this value; None: no clipping."""
    target_update: Literal["hard", "polyak"] = "hard"
    """Hard copy every ``target_update_period`` updates, or Polyak averaging with ``tau``."""
    target_update_period: int = 500
    """Gradient updates between target updates."""
    tau: float = 1.0
    """Polyak coefficient (1.0 is a hard copy)."""

    def validate(self, prefix: str = "agent") -> None:
        _check(0 <= self.gamma <= 1, f"{prefix}.gamma", "in [0, 1]", self.gamma)
        _check(self.lr > 0, f"{prefix}.lr", "> 0", self.lr)
        _check(self.adam_eps > 0, f"{prefix}.adam_eps", "> 0", self.adam_eps)
        clip = self.grad_clip_norm
        _check(clip is None or clip > 0, f"{prefix}.grad_clip_norm", "> 0 or null", clip)
        _check(
            self.target_update_period >= 1,
            f"{prefix}.target_update_period",
            ">= 1",
            self.target_update_period,
        )
        _check(0 < self.tau <= 1, f"{prefix}.tau", "in (0, 1]", self.tau)


@dataclass
class TrainConfig:
    """The training loop's schedule."""

    total_steps: int = 50_000
    """Env steps to train for (summed over parallel envs)."""
    num_envs: int = 1
    """Parallel environments (gymnasium.vector)."""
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

    def validate(self, prefix: str = "train") -> None:
        for name in (
            "total_steps",
            "num_envs",
            "train_every",
            "gradient_steps",
            "log_every_updates",
        ):
            value = getattr(self, name)
            _check(value >= 1, f"{prefix}.{name}", ">= 1", value)
        _check(self.learning_starts >= 0, f"{prefix}.learning_starts", ">= 0", self.learning_starts)


@dataclass
class EvalConfig:
    """Periodic greedy evaluation on a separate environment."""

    every_steps: int = 1_000
    """Env steps between evaluations; 0 disables evaluation."""
    episodes: int = 10
    """Episodes per evaluation."""

    def validate(self, prefix: str = "eval") -> None:
        _check(self.every_steps >= 0, f"{prefix}.every_steps", ">= 0", self.every_steps)
        _check(self.episodes >= 1, f"{prefix}.episodes", ">= 1", self.episodes)


@dataclass
class EarlyStopConfig:
    """The thesis' optimal policy extraction: stop once a score is reached K times in a row."""

    threshold: float | None = None
    """Score to reach; None disables early stopping."""
    times_in_a_row: int = 5
    """How many consecutive scores >= threshold trigger it."""
    source: Literal["train", "eval"] = "train"
    """Count training episode returns or greedy evaluation means."""
    action: Literal["stop", "freeze"] = "stop"
    """``stop`` ends training; ``freeze`` stops learning but keeps acting (and evaluating)."""

    def validate(self, prefix: str = "early_stop") -> None:
        _check(self.times_in_a_row >= 1, f"{prefix}.times_in_a_row", ">= 1", self.times_in_a_row)


@dataclass
class CheckpointConfig:
    """Periodic checkpoints in ``<run_dir>/checkpoints`` (see ``dqnlib train --resume``)."""

    every_steps: int = 10_000
    """Env steps between checkpoints; 0 disables them."""
    keep: int = 3
    """How many of the newest checkpoints are kept."""

    def validate(self, prefix: str = "checkpoint") -> None:
        _check(self.every_steps >= 0, f"{prefix}.every_steps", ">= 0", self.every_steps)
        _check(self.keep >= 1, f"{prefix}.keep", ">= 1", self.keep)


@dataclass
class DivergenceConfig:
    """The divergence guard: non-finite values, or |Q| beyond margin * r_max / (1 - gamma)."""

    action: Literal["off", "stop", "rollback"] = "stop"
    """What to do on divergence: nothing, stop the run, or roll back and lower the rate."""
    margin: float = 2.0
    """|Q| bound = margin * r_max / (1 - gamma)."""
    reward_bound: float | None = None
    """r_max; null: the largest |reward| seen so far."""
    patience: int = 3
    """Consecutive logged updates over the bound that count as divergence."""
    lr_factor: float = 0.5
    """On rollback the learning rate is multiplied by this."""
    max_rollbacks: int = 5
    """After this many rollbacks the run stops."""

    def validate(self, prefix: str = "divergence") -> None:
        _check(self.margin >= 1, f"{prefix}.margin", ">= 1", self.margin)
        rb = self.reward_bound
        _check(rb is None or rb > 0, f"{prefix}.reward_bound", "> 0 or null", rb)
        _check(self.patience >= 1, f"{prefix}.patience", ">= 1", self.patience)
        _check(0 < self.lr_factor < 1, f"{prefix}.lr_factor", "in (0, 1)", self.lr_factor)
        _check(self.max_rollbacks >= 0, f"{prefix}.max_rollbacks", ">= 0", self.max_rollbacks)


@dataclass
class Config:
    """Everything a training run needs; saved as ``config.json`` in the run directory."""

    env_id: str = "CartPole-v1"
    """A registered gymnasium environment id."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for every env made from ``env_id`` (training and evaluation), e.g.
    ``{"reward_scale": 0.01}`` for ``dqnlib/Pick-v0`` or ``{"max_episode_steps": 300}``."""
    seed: int = 0
    """Seed of every random part (envs, networks, replay, exploration)."""
    device: str = "cpu"
    """Torch device."""
    torch_threads: int | None = 1
    """Torch intra-op threads, set for the whole process by ``build_trainer`` (1 is fastest
    for small networks on a CPU: more threads spin on tiny ops); null keeps torch's default."""
    flush_denormal: bool = True
    """Flush denormal floats to zero on the CPU, set for the whole process by ``build_trainer``.
    Adam's second-moment estimates of tiny gradients fall into the denormal range, where CPU
    arithmetic is many times slower: on a 2-core Xeon it tripled the cost of an Adam step of
    the CartPole network. False leaves the process as it is."""
    network: NetworkConfig = field(default_factory=NetworkConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    early_stop: EarlyStopConfig = field(default_factory=EarlyStopConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    divergence: DivergenceConfig = field(default_factory=DivergenceConfig)

    def validate(self) -> Config:
        """Check every field; raise ``ConfigError`` naming the first bad one."""
        _check(bool(self.env_id), "env_id", "a non-empty environment id", self.env_id)
        threads = self.torch_threads
        _check(threads is None or threads >= 1, "torch_threads", ">= 1 or null", threads)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if dataclasses.is_dataclass(value):
                value.validate(f.name)
        return self

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (JSON-able)."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)


# ------------------------------------------------------------------- building from dicts
def _coerce(value: Any, hint: Any, key: str) -> Any:
    """Convert ``value`` to the type ``hint``, raising ``ConfigError`` naming ``key``."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _coerce(value, arg, key)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError("; or ".join(errors))
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"{key} must be one of {list(args)}, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        item = args[0]
        if dataclasses.is_dataclass(item):
            items = [_from_dict(item, v, f"{key}[{i}]") for i, v in enumerate(value)]
        else:
            items = [_coerce(v, item, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise ConfigError(f"{key} must be a mapping with string keys, got {value!r}")
        return dict(value)
    if dataclasses.is_dataclass(hint):
        return _from_dict(hint, value, key)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key} must be true or false, got {value!r}")
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        return value
    raise ConfigError(f"{key}: unsupported type {hint!r}")


def _from_dict(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or 'config'} must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown config key {where}{unknown[0]} (known: {sorted(names)})")
    kwargs = {
        name: _coerce(value, hints[name], f"{prefix}.{name}" if prefix else name)
        for name, value in data.items()
    }
    return cls(**kwargs)


def merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Recursively merge ``override`` into a copy of ``base`` (lists are replaced, not merged)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def config_from_dict(data: dict[str, Any]) -> Config:
    """Build and validate a ``Config`` from a (partial) nested dict; unknown keys are rejected."""
    full = merge(Config().to_dict(), data)
    config = _from_dict(Config, full, "")
    return config.validate()


def parse_override(text: str) -> dict[str, Any]:
    """Turn ``a.b=value`` into ``{"a": {"b": value}}``; the value is read as JSON, else a string."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise ConfigError(f"override must look like key=value, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    out: dict[str, Any] = {}
    node = out
    parts = key.strip().split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out
