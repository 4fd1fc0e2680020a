"""The sections that say what learns: the network, the update rule and optimizer, the returns,
the replay memory and the exploration. Each field is declared once (``dqnlib.config.fields``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from dqnlib import registry
from dqnlib.config.base import ConfigError, PartSpec, check
from dqnlib.config.fields import Each, Ge, Gt, NonEmpty, Registered, Section, Within, check_fields


@dataclass
class NetworkConfig:
    """The Q-network: torso + head."""

    hidden_sizes: Annotated[tuple[int, ...], NonEmpty(), Each(Gt(0))] = (256, 256)
    """Hidden layer sizes of the MLP torso (ignored for CNN torsos)."""
    dueling: bool = False
    """Use the dueling head Q = V + (A - agg_a A)."""
    dueling_aggregator: Literal["mean", "max"] = "mean"
    """How the dueling head centres the advantages."""
    torso: Literal["auto", "mlp", "nature", "small"] = "auto"
    """Torso kind; ``auto`` picks an MLP for vectors and a CNN for images."""
    input_scale: Annotated[
        tuple[float, ...] | Literal["bounds"] | None, NonEmpty(), Each(Gt(0))
    ] = None
    """MLP torso: multiply the observation features by these fixed factors (one per feature,
    or one for all) before the first layer; ``bounds``: 1 / max(|low|, |high|) of each
    feature with finite bounds in the observation space (1 for the others); null: unscaled."""
    head: Annotated[str, Registered("head", also=("q",))] = "q"
    """``q``: one value per action; a registered head (``dqnlib.register("head", ...)``):
    ``categorical`` (C51: args ``atoms`` 51, ``v_min`` -10,
    ``v_max`` 10), ``quantile`` (QR-DQN: ``quantiles`` 200) or ``implicit_quantile`` (IQN:
    ``embedding`` 64, ``acting_samples`` 32) give a distribution per action, learned by the
    rule of the same name; their forward is the expected Q. ``dueling`` applies to each."""
    head_args: dict[str, Any] = field(default_factory=dict)
    """The head's arguments (see ``head``); empty for ``q``."""
    noisy: bool = False
    """NoisyNets: the head's layers are factorised Gaussian noisy layers (set the
    exploration's epsilon to 0 to explore by the noise alone)."""
    noisy_sigma0: Annotated[float, Ge(0)] = 0.5
    """The noisy layers' initial noise scale sigma0 (the paper's 0.5)."""
    layer_norm: bool = False
    """LayerNorm before each activation of the torso (PQN's networks)."""
    recurrent: Literal["lstm", "gru"] | None = None
    """A recurrent core between the torso and the head (DRQN, R2D2): the network carries a
    state per env, learns from sequences (the ``sequence`` section) and acts with no frame
    stack needed; null: feed-forward."""
    recurrent_size: Annotated[int, Gt(0)] = 128
    """The recurrent core's hidden size (the head's input)."""

    def validate(self, prefix: str = "network") -> None:
        """Check every field against its declaration; a registered head checks its arguments.

        Args:
            prefix: The section's key in the messages.

        Raises:
            ConfigError: Naming the first bad key.
        """
        check_fields(self, prefix)
        if self.head == "q":
            check(not self.head_args, f"{prefix}.head_args", "empty for head 'q'", self.head_args)
            return
        try:  # the head checks its own arguments
            registry.lookup("head", self.head)(1, 1, **self.head_args)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{prefix}.head_args: {err}") from None


@dataclass
class ReturnsConfig(Section, key="returns"):
    """The n-step discounted returns, resolved once as each transition is stored (the
    collector's accumulator, a replay's inlet) and bounding |Q| in the divergence guard."""

    gamma: Annotated[float, Within(0, 1)] = 0.99
    """Discount factor."""
    n_step: Annotated[int, Ge(1)] = 1
    """n of the n-step return."""


@dataclass
class SequenceConfig:
    """Recurrent learning (``network.recurrent`` set): how episodes are cut into sequences,
    how each starts and how its priority is mixed. A sequence is one replay slot:
    ``train.batch_size`` counts sequences, ``replay.capacity`` steps (``ceil(capacity /
    length)`` sequences); ``returns.n_step`` targets are summed inside each sequence."""

    length: Annotated[int | None, Ge(1)] = None
    """Trained steps per sequence; null: the env's ``max_episode_steps`` when at most 80
    (whole episodes), else R2D2's 80 (recorded as the number)."""
    overlap: Annotated[int | None, Ge(0)] = None
    """Steps shared by consecutive sequences of an episode (< ``length``); null: 0 for whole
    episodes, else R2D2's 40 (at most half a given ``length``)."""
    burn_in: Annotated[int | None, Ge(0)] = None
    """Steps before each sequence unrolled only to warm the state (no loss, no gradient);
    null: 0 for whole episodes, else R2D2's 40 (at most half a given ``length``)."""
    initial_state: Literal["stored", "zero"] = "stored"
    """Where each sequence's unroll starts: ``stored``, the actor's state stored with it
    (R2D2); ``zero``, the zero state (DRQN's, R2D2's ablation)."""
    priority_eta: Annotated[float, Within(0, 1)] = 0.9
    """A sequence's priority: eta max |TD error| + (1 - eta) mean |TD error| over its
    trained steps (R2D2's 0.9), for a prioritized ``replay.sampler``."""

    def validate(self, prefix: str = "sequence") -> None:
        """Check every field against its declaration, and that the overlap is below the length.

        Args:
            prefix: The section's key in the messages.

        Raises:
            ConfigError: Naming the first bad key.
        """
        check_fields(self, prefix)
        if self.length is not None and self.overlap is not None:
            check(
                self.overlap < self.length,
                f"{prefix}.overlap",
                f"< sequence.length ({self.length})",
                self.overlap,
            )


@dataclass
class PartitionConfig:
    """One small partition of the thesis' partitioned memory."""

    name: str = "failure"
    """Partition name (used in logs: fill levels)."""
    capacity: Annotated[int, Gt(0)] = 10_000
    """How many transitions the partition holds."""
    share: Annotated[int | float, Gt(0)] = 0.1
    """Items of every batch taken from it: an int count (>= 1) or a fraction in (0, 1)."""
    route: PartSpec = field(default_factory=lambda: PartSpec("terminated"))
    """Which transitions go here: a registered route (``terminated``; ``flag`` with
    ``args.name``, short ``flag:NAME``, e.g. ``flag:life_lost``; your own from
    ``dqnlib.register("route", ...)``), or ``key``: transitions whose partition key is ``key``."""
    key: str | None = None
    """With ``route=key``: the partition key (e.g. a start mode) routed here."""
    dataset: Annotated[str | None, NonEmpty()] = None
    """A Minari dataset (id or path, as ``offline.dataset``) loaded into this partition when
    the run starts: demonstrations kept apart with their ``share`` of every batch while the
    agent collects into the main memory (offline-to-online); ``capacity`` is set to its size
    and ``route`` must be ``none`` (nothing online goes here). Null: filled online."""

    def validate(self, prefix: str) -> None:
        """Check every field against its declaration, and that route ``key`` has a ``key``.

        Args:
            prefix: The partition's key in the messages (e.g. ``replay.partitions[0]``).

        Raises:
            ConfigError: Naming the first bad key.
        """
        check_fields(self, prefix)
        check(
            self.route.name != "key" or self.key is not None,
            f"{prefix}.key",
            "set when route is 'key'",
            self.key,
        )
        check(
            self.dataset is None or self.route.name == "none",
            f"{prefix}.route",
            "'none' with a dataset (the partition holds the dataset, nothing online)",
            self.route.name,
        )


@dataclass
class ReplayConfig:
    """Experience replay: storage size, sampler and partitions."""

    capacity: Annotated[int, Gt(0)] = 100_000
    """Transitions held by the main partition."""
    sampler: PartSpec = field(default_factory=lambda: PartSpec("uniform"))
    """How each partition samples: a registered sampler, ``uniform`` or ``prioritized``
    (Schaul et al. 2016; args ``alpha`` 0.6, ``beta_start`` 0.4 annealed linearly to
    ``beta_end`` 1.0 over ``beta_steps`` 100,000 env steps, ``eps`` 1e-6), or your own."""
    flag_infos: list[str] = field(default_factory=list)
    """Info fields passed to every partition route as per-step flags besides those the
    ``flag`` routes read (for routes of your own)."""
    partitions: list[PartitionConfig] = field(default_factory=list)
    """Small partitions, each with its share of every batch (the thesis' partitioned memory),
    uniquely named."""
    key_info: str = "start_mode"
    """Info field read at each episode start as the partition key of ``route=key`` partitions."""
    main_key: str = "main"
    """The key whose transitions go to the main memory (e.g. the ``far`` start mode)."""
    frame_storage: bool | None = None
    """Keep each frame of stacked-frame observations once (``FrameStorage``, ~1 frame per
    transition instead of 2 x stack); null: on for uint8 observations whose first axis is a
    frame stack (strictly the smallest, e.g. (4, 84, 84)), off otherwise."""

    def validate(self, prefix: str = "replay") -> None:
        """Check every field and partition against its declaration, and the partitions' names.

        Args:
            prefix: The section's key in the messages.

        Raises:
            ConfigError: Naming the first bad key.
        """
        check_fields(self, prefix)
        names = [p.name for p in self.partitions]
        check(len(set(names)) == len(names), f"{prefix}.partitions", "uniquely named", names)


@dataclass
class ExplorationConfig(Section, key="exploration"):
    """epsilon-greedy with a linear decay to a floor, and optional fully random episodes."""

    eps_start: Annotated[float, Within(0, 1)] = 1.0
    """epsilon at step 0."""
    eps_end: Annotated[float, Within(0, 1)] = 0.05
    """epsilon floor, reached after ``eps_steps``."""
    eps_steps: Annotated[int, Gt(0)] = 10_000
    """Env steps of the linear decay."""
    random_episode_every: Annotated[int | None, Ge(1)] = None
    """Every k-th episode is played fully at random (the thesis uses k = 25); None: never."""


@dataclass
class AgentConfig(Section, key="agent"):
    """The update rule: target, loss, optimizer and target-network schedule."""

    rule: PartSpec = field(
        default_factory=lambda: PartSpec("td", {"target": "double", "loss": "huber"})
    )
    """The update rule, a registered name with its args: ``td`` takes ``target`` (``dqn``:
    DQN's max; ``double``: Double DQN's online argmax evaluated by the target network) and
    ``loss`` (``huber`` or ``mse``), each a registered name too."""
    lr: Annotated[float, Gt(0)] = 1e-3
    """Adam learning rate."""
    lr_end: Annotated[float | None, Ge(0)] = None
    """The learning rate at env step ``lr_steps``, reached linearly from ``lr`` (PQN anneals
    to 0); None: ``lr`` throughout."""
    lr_steps: Annotated[int | None, Ge(1)] = None
    """Env steps of the learning-rate decay; None: ``train.total_steps`` (recorded as the
    number)."""
    adam_eps: Annotated[float, Gt(0)] = 1e-8
    """Adam epsilon."""
    fused_adam: bool = True
    """Use torch's fused Adam kernel (one kernel for all parameters)."""
    grad_clip_norm: Annotated[float | None, Gt(0)] = 10.0
    """Clip the gradient norm to this value; None: no clipping."""
    target_update: Literal["hard", "polyak"] = "hard"
    """Hard copy every ``target_update_period`` updates, or Polyak averaging with ``tau``."""
    target_update_period: Annotated[int, Ge(1)] = 500
    """Gradient updates between target updates."""
    tau: Annotated[float, Within(0, 1, "(]")] = 1.0
    """Polyak coefficient (1.0 is a hard copy)."""
