"""The sections that say what learns: the network, the update rule and optimizer, the replay
memory and the exploration."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

from dqnlib import registry
from dqnlib.config.base import ConfigError, PartSpec, check


@dataclass
class NetworkConfig:
    """The Q-network: torso + head.

    Args:
        hidden_sizes: The MLP torso's hidden layer widths.
        dueling: Whether the head is dueling.
        dueling_aggregator: "mean" or "max".
        torso: "auto", "mlp", "nature" or "small".
        input_scale: Fixed feature factors, "bounds", or None (unscaled).
        head: "q", "categorical", "quantile" or "implicit_quantile".
        head_args: The distributional head's arguments; empty for "q".
        noisy: Whether the head's layers are noisy.
        noisy_sigma0: The noisy layers' initial noise scale.
        layer_norm: Whether the torso normalises before each activation.
    """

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
    head: str = "q"
    """``q``: one value per action; a registered head (``dqnlib.register("head", ...)``):
    ``categorical`` (C51: args ``atoms`` 51, ``v_min`` -10,
    ``v_max`` 10), ``quantile`` (QR-DQN: ``quantiles`` 200) or ``implicit_quantile`` (IQN:
    ``embedding`` 64, ``acting_samples`` 32) give a distribution per action, learned by the
    rule of the same name; their forward is the expected Q. ``dueling`` applies to each."""
    head_args: dict[str, Any] = field(default_factory=dict)
    """The head's arguments (see ``head``)."""
    noisy: bool = False
    """NoisyNets: the head's layers are factorised Gaussian noisy layers (set the
    exploration's epsilon to 0 to explore by the noise alone)."""
    noisy_sigma0: float = 0.5
    """The noisy layers' initial noise scale sigma0 (the paper's 0.5)."""
    layer_norm: bool = False
    """LayerNorm before each activation of the torso (PQN's networks)."""

    def validate(self, prefix: str = "network") -> None:
        """Check every field (a distributional head checks its own arguments).

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is invalid.
        """
        heads = ("q", *registry.names("head"))
        check(self.head in heads, f"{prefix}.head", f"one of {heads}", self.head)
        if self.head == "q":
            check(not self.head_args, f"{prefix}.head_args", "empty for head 'q'", self.head_args)
        else:
            try:  # the head checks its own arguments
                registry.lookup("head", self.head)(1, 1, **self.head_args)
            except (TypeError, ValueError) as err:
                raise ConfigError(f"{prefix}.head_args: {err}") from None
        sigma = self.noisy_sigma0
        check(math.isfinite(sigma) and sigma >= 0, f"{prefix}.noisy_sigma0", "a finite number >= 0",
              sigma)  # fmt: skip
        check(
            len(self.hidden_sizes) > 0 and all(h > 0 for h in self.hidden_sizes),
            f"{prefix}.hidden_sizes",
            "a non-empty list of positive ints",
            self.hidden_sizes,
        )
        scale = self.input_scale
        check(
            scale is None
            or scale == "bounds"
            or (len(scale) > 0 and all(math.isfinite(v) and v > 0 for v in scale)),
            f"{prefix}.input_scale",
            "null, 'bounds' or a non-empty list of finite numbers > 0",
            scale,
        )


@dataclass
class PartitionConfig:
    """One small partition of the thesis' partitioned memory.

    Args:
        name: The partition's name.
        capacity: Transitions held.
        share: Items per batch: an int count or a fraction.
        route: A registered route, or "key".
        key: With route "key": the partition key routed here.
    """

    name: str = "failure"
    """Partition name (used in logs: fill levels)."""
    capacity: int = 10_000
    """How many transitions the partition holds."""
    share: int | float = 0.1
    """Items of every batch taken from it: an int count (>= 1) or a fraction in (0, 1)."""
    route: PartSpec = field(default_factory=lambda: PartSpec("terminated"))
    """Which transitions go here: a registered route (``terminated``; ``flag`` with
    ``args.name``, short ``flag:NAME``, e.g. ``flag:life_lost``; your own from
    ``dqnlib.register("route", ...)``), or ``key``: transitions whose partition key is ``key``."""
    key: str | None = None
    """With ``route=key``: the partition key (e.g. a start mode) routed here."""

    def validate(self, prefix: str) -> None:
        """Check every field.

        Args:
            prefix: The key the error messages put before each field (e.g.
                ``replay.partitions[0]``).

        Raises:
            ConfigError: If a value is invalid.
        """
        check(self.capacity > 0, f"{prefix}.capacity", "> 0", self.capacity)
        check(self.share > 0, f"{prefix}.share", "> 0 (a count or a fraction)", self.share)
        self.route.validate(f"{prefix}.route")
        check(
            self.route.name != "key" or self.key is not None,
            f"{prefix}.key",
            "set when route is 'key'",
            self.key,
        )


@dataclass
class ReplayConfig:
    """Experience replay: storage size, batch, n-step, sampler and partitions.

    Args:
        capacity: Transitions held by the main memory.
        batch_size: Transitions per gradient step.
        n_step: n of the n-step return.
        sampler: A registered sampler ("uniform", "prioritized") with its args.
        flag_infos: Extra info fields passed to the routes as per-step flags.
        partitions: The small partitions.
        key_info: The reset info field read as each episode's partition key.
        main_key: The key whose transitions go to main.
        frame_storage: Whether to keep each stacked frame once; None: on for uint8 frame stacks.
    """

    capacity: int = 100_000
    """Transitions held by the main partition."""
    batch_size: int = 64
    """Transitions per gradient step."""
    n_step: int = 1
    """n of the n-step return."""
    sampler: PartSpec = field(default_factory=lambda: PartSpec("uniform"))
    """How each partition samples: a registered sampler, ``uniform`` or ``prioritized``
    (Schaul et al. 2016; args ``alpha`` 0.6, ``beta_start`` 0.4 annealed linearly to
    ``beta_end`` 1.0 over ``beta_steps`` 100,000 env steps, ``eps`` 1e-6), or your own."""
    flag_infos: list[str] = field(default_factory=list)
    """Info fields passed to every partition route as per-step flags besides those the
    ``flag`` routes read (for routes of your own)."""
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
        """Check every field and each partition.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is invalid.
        """
        check(self.capacity > 0, f"{prefix}.capacity", "> 0", self.capacity)
        check(self.batch_size > 0, f"{prefix}.batch_size", "> 0", self.batch_size)
        check(self.n_step >= 1, f"{prefix}.n_step", ">= 1", self.n_step)
        self.sampler.validate(f"{prefix}.sampler")
        check(self.batch_size <= self.capacity, f"{prefix}.batch_size",
              f"<= {prefix}.capacity ({self.capacity})", self.batch_size)  # fmt: skip
        names = [p.name for p in self.partitions]
        check(len(set(names)) == len(names), f"{prefix}.partitions", "uniquely named", names)
        for i, part in enumerate(self.partitions):
            part.validate(f"{prefix}.partitions[{i}]")


@dataclass
class ExplorationConfig:
    """epsilon-greedy with a linear decay to a floor, and optional fully random episodes.

    Args:
        eps_start: epsilon at step 0, in [0, 1].
        eps_end: The floor, in [0, 1].
        eps_steps: Env steps of the linear decay.
        random_episode_every: Every k-th episode fully random; None: never.
    """

    eps_start: float = 1.0
    """epsilon at step 0."""
    eps_end: float = 0.05
    """epsilon floor, reached after ``eps_steps``."""
    eps_steps: int = 10_000
    """Env steps of the linear decay."""
    random_episode_every: int | None = None
    """Every k-th episode is played fully at random (the thesis uses k = 25); None: never."""

    def validate(self, prefix: str = "exploration") -> None:
        """Check every field.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is invalid.
        """
        check(0 <= self.eps_start <= 1, f"{prefix}.eps_start", "in [0, 1]", self.eps_start)
        check(0 <= self.eps_end <= 1, f"{prefix}.eps_end", "in [0, 1]", self.eps_end)
        check(self.eps_steps > 0, f"{prefix}.eps_steps", "> 0", self.eps_steps)
        k = self.random_episode_every
        check(k is None or k >= 1, f"{prefix}.random_episode_every", ">= 1 or null", k)


@dataclass
class AgentConfig:
    """The update rule: target, loss, optimizer and target-network schedule.

    Args:
        rule: The update rule, a registered name with args.
        gamma: The discount factor, in [0, 1].
        lr: Adam's learning rate.
        lr_end: The learning rate ``lr`` decays to, linearly over ``lr_steps`` env steps; None:
            ``lr`` throughout.
        lr_steps: Env steps of that decay; None: ``train.total_steps`` (recorded as the number).
        adam_eps: Adam's epsilon.
        fused_adam: Whether to use torch's fused Adam.
        grad_clip_norm: The gradient norm clip; None: none.
        target_update: "hard" or "polyak".
        target_update_period: Gradient updates between target updates.
        tau: The Polyak coefficient, in (0, 1].
    """

    rule: PartSpec = field(
        default_factory=lambda: PartSpec("td", {"target": "double", "loss": "huber"})
    )
    """The update rule, a registered name with its args: ``td`` takes ``target`` (``dqn``:
    DQN's max; ``double``: Double DQN's online argmax evaluated by the target network) and
    ``loss`` (``huber`` or ``mse``), each a registered name too."""
    gamma: float = 0.99
    """Discount factor."""
    lr: float = 1e-3
    """Adam learning rate."""
    lr_end: float | None = None
    """The learning rate at env step ``lr_steps``, reached linearly from ``lr`` (PQN anneals
    to 0); None: ``lr`` throughout."""
    lr_steps: int | None = None
    """Env steps of the learning-rate decay; None: ``train.total_steps``."""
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
        """Check every field.

        Args:
            prefix: The section name the error messages put before each key.

        Raises:
            ConfigError: If a value is invalid.
        """
        self.rule.validate(f"{prefix}.rule")
        check(0 <= self.gamma <= 1, f"{prefix}.gamma", "in [0, 1]", self.gamma)
        check(self.lr > 0, f"{prefix}.lr", "> 0", self.lr)
        end, steps = self.lr_end, self.lr_steps
        check(end is None or end >= 0, f"{prefix}.lr_end", ">= 0 or null", end)
        check(steps is None or steps >= 1, f"{prefix}.lr_steps", ">= 1 or null", steps)
        check(self.adam_eps > 0, f"{prefix}.adam_eps", "> 0", self.adam_eps)
        clip = self.grad_clip_norm
        check(clip is None or clip > 0, f"{prefix}.grad_clip_norm", "> 0 or null", clip)
        check(
            self.target_update_period >= 1,
            f"{prefix}.target_update_period",
            ">= 1",
            self.target_update_period,
        )
        check(0 < self.tau <= 1, f"{prefix}.tau", "in (0, 1]", self.tau)
