"""build_q_network: pick a torso and head that fit an observation space."""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from torch import nn

from dqnlib import registry
from dqnlib.networks._checks import check_positive
from dqnlib.networks.branching import BranchingHead
from dqnlib.networks.encoders import FlatFloat, MultiInputTorso, OneHot
from dqnlib.networks.heads import Aggregator, DuelingHead, QHead
from dqnlib.networks.noisy import NoisyLinear
from dqnlib.networks.q_network import QNetwork
from dqnlib.networks.recurrent import CoreKind, RecurrentCore, RecurrentQNetwork
from dqnlib.networks.torsos import ChannelsFirst, MLPTorso, NatureCNN, SmallCNN
from dqnlib.spaces import SpaceError, observation_layout

TorsoName = Literal["auto", "mlp", "nature", "small"]
_TORSOS = ("auto", "mlp", "nature", "small")
_SUPPORTED = (
    "supported: Box (vectors, 3-D images CHW or HWC), Discrete, MultiDiscrete, MultiBinary and "
    "Dict/Tuple of them"
)


def _is_channels_last(shape: tuple[int, ...]) -> bool:
    """Channels-first only when the first dim is strictly the smallest, e.g. (4, 84, 84)."""
    return not (shape[0] < shape[1] and shape[0] < shape[2])


def bounds_input_scale(observation_space: gym.spaces.Box) -> list[float]:
    """Per-feature factors that map each finitely bounded feature into [-1, 1]:
    1 / max(|low|, |high|); features with an infinite (or zero) bound keep factor 1.

    CartPole-v1: position bound 4.8 -> 0.208, pole angle 0.419 rad -> 2.39, the two
    velocities (unbounded) 1.0. The bounds are those of the values the torso sees: uint8
    observations, which `scale_inputs` has already divided by 255, have theirs divided too.

    Args:
        observation_space: A Box space.

    Returns:
        One factor per (flattened) feature.

    Raises:
        ValueError: If no feature has finite, non-zero bounds.
    """
    low = np.asarray(observation_space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(observation_space.high, dtype=np.float64).reshape(-1)
    if observation_space.dtype == np.uint8:
        low, high = low / 255.0, high / 255.0
    magnitude = np.maximum(np.abs(low), np.abs(high))
    bounded = np.isfinite(low) & np.isfinite(high) & (magnitude > 0)
    if not bounded.any():
        raise ValueError(
            f"input_scale='bounds' needs finite bounds, but no feature of {observation_space!r} "
            "has them; give the factors as a list instead"
        )
    factors = np.ones_like(magnitude)
    factors[bounded] = 1.0 / magnitude[bounded]
    return factors.tolist()


def build_q_network(
    observation_space: gym.spaces.Space,
    n_actions: int | Sequence[int],
    *,
    hidden_sizes: Sequence[int] = (256, 256),
    dueling: bool = False,
    dueling_aggregator: Aggregator = "mean",
    torso: TorsoName = "auto",
    channels_last: bool | None = None,
    input_scale: float | Sequence[float] | Literal["bounds"] | None = None,
    head: str = "q",
    head_args: Mapping[str, Any] | None = None,
    noisy: bool = False,
    noisy_sigma0: float = 0.5,
    layer_norm: bool = False,
    recurrent: CoreKind | None = None,
    recurrent_size: int = 128,
) -> QNetwork | RecurrentQNetwork:
    """Build a QNetwork for `observation_space` with `n_actions` outputs.

    Observation spaces (see `dqnlib.spaces`): Box, Discrete and MultiDiscrete (one-hot codes
    into an MLP), MultiBinary (bits into an MLP), Dict/Tuple of them (`MultiInputTorso`: a CNN
    per image entry, one MLP over the other entries' codes, features concatenated).
    torso="auto": 1-D Box -> MLPTorso(hidden_sizes); 3-D Box with H, W >= 36 -> NatureCNN
    (resize frames to 84x84 to match the published setup); smaller 3-D Box -> SmallCNN.
    "mlp" flattens a Box of any shape. `channels_last=None` guesses the image layout
    (HWC unless the first dim is strictly the smallest); HWC images are permuted to CHW.
    `input_scale` (MLP torso only): fixed factors the observation features are multiplied by,
    or "bounds" for `bounds_input_scale(observation_space)`.
    `head`: "q" (one value per action), or a head registered as kind "head" (built in:
    "categorical" args atoms/v_min/v_max, "quantile" args quantiles, "implicit_quantile"
    args embedding/acting_samples, given in `head_args`); `dueling` applies to every head.
    `n_actions` a sequence (``MultiDiscrete`` actions, one count per dimension): a
    `BranchingHead` (one advantage stream per dimension, a shared value with `dueling`;
    Q-values ``[batch, D, max(n_actions)]``), head "q" only.
    `noisy`: the head's layers are `NoisyLinear(sigma0=noisy_sigma0)`. `layer_norm`: the
    torso's layers are normalised before each activation (PQN). `recurrent` ("lstm" or
    "gru"): a `RecurrentQNetwork`, the torso's features through a core of `recurrent_size`
    into the head (DRQN, R2D2).

    Args:
        observation_space: The env's observation space.
        n_actions: The number of actions (a Discrete action space), or one count per dimension
            (MultiDiscrete: a ``BranchingHead``).
        hidden_sizes: The MLP's hidden layer widths; default two of 256.
        dueling: Whether the head is dueling.
        dueling_aggregator: The dueling baseline, "mean" or "max".
        torso: "auto" (by the observation's shape), "mlp", "nature" or "small".
        channels_last: Whether images are HWC; None: guessed from the shape.
        input_scale: Fixed factors for the MLP's features (one, or one per feature) or "bounds";
            None: no scaling.
        head: "q", "categorical", "quantile" or "implicit_quantile".
        head_args: Keyword arguments of a distributional head (None: its defaults); none for "q".
        noisy: Whether the head's layers are ``NoisyLinear``.
        noisy_sigma0: The noisy layers' initial noise scale.
        layer_norm: Whether the torso's layers are normalised before each activation.
        recurrent: The recurrent core, "lstm" or "gru"; None: a feed-forward ``QNetwork``.
        recurrent_size: The core's hidden size (with ``recurrent``).

    Returns:
        The ``QNetwork`` (a ``RecurrentQNetwork`` with ``recurrent``).

    Raises:
        TypeError: If the observation space is not supported.
        ValueError: If the options do not fit together or the space (unknown torso or head,
            head_args for "q", a distributional head with MultiDiscrete actions, input_scale with a
            CNN or Dict/Tuple space).
    """
    try:
        layout = observation_layout(observation_space)
    except SpaceError as err:
        raise TypeError(f"{err}; {_SUPPORTED}") from None
    branches = None if isinstance(n_actions, (int, np.integer)) else [int(n) for n in n_actions]
    for count in branches or [n_actions]:
        check_positive("n_actions", count)
    if branches is not None and head != "q":
        raise ValueError(
            f"head {head!r} has no branching form: MultiDiscrete actions (n_actions "
            f"{branches}) take head 'q' (a BranchingHead)"
        )
    if torso not in _TORSOS:
        raise ValueError(f"torso must be one of {_TORSOS}, got {torso!r}")
    heads = registry.names("head")
    if head != "q" and head not in heads:
        raise ValueError(f"head must be 'q' or one of {heads}, got {head!r}")
    if head == "q" and head_args:
        raise ValueError(f"head 'q' takes no head_args, got {dict(head_args)!r}")
    if layout.structured:
        if input_scale is not None:
            raise ValueError(
                "input_scale applies to a single vector observation, not to a Dict/Tuple space "
                "(scale the entries in the env, or give a network of your own)"
            )
        body, features = _build_multi_input(
            layout.entries, hidden_sizes, torso, channels_last, layer_norm
        )
    elif not isinstance(observation_space, gym.spaces.Box):
        if torso not in ("auto", "mlp") or input_scale is not None:
            raise ValueError(
                f"observation space {observation_space} is encoded for an MLP torso: torso must "
                f"be 'auto' or 'mlp' and input_scale unset, got torso={torso!r}, "
                f"input_scale={input_scale!r}"
            )
        encoder = _vector_encoder(observation_space)
        mlp = MLPTorso(encoder.out_features, hidden_sizes, layer_norm=layer_norm)
        body, features = nn.Sequential(encoder, mlp), mlp.out_features
    else:
        body, features = _build_box(
            observation_space, hidden_sizes, torso, channels_last, input_scale, layer_norm
        )
    core = None
    if recurrent is not None:
        core = RecurrentCore(recurrent, features, recurrent_size)
        features = core.size
    linear = functools.partial(NoisyLinear, sigma0=noisy_sigma0) if noisy else nn.Linear
    if branches is not None:
        out: nn.Module = BranchingHead(
            features, branches, dueling=dueling, aggregator=dueling_aggregator, linear=linear
        )
    elif head != "q":
        distributional = registry.lookup("head", head)
        out = distributional(
            features,
            n_actions,
            dueling=dueling,
            aggregator=dueling_aggregator,
            linear=linear,
            **dict(head_args or {}),
        )
    elif dueling:
        out = DuelingHead(features, n_actions, aggregator=dueling_aggregator, linear=linear)
    else:
        out = QHead(features, n_actions, linear=linear)
    return QNetwork(body, out) if core is None else RecurrentQNetwork(body, core, out)


def _build_box(
    space: gym.spaces.Box,
    hidden_sizes: Sequence[int],
    torso: TorsoName,
    channels_last: bool | None,
    input_scale: float | Sequence[float] | Literal["bounds"] | None,
    layer_norm: bool,
) -> tuple[nn.Module, int]:
    """The torso of a single Box observation and its feature size."""
    shape = tuple(space.shape)
    if torso == "mlp" or (torso == "auto" and len(shape) == 1):
        if isinstance(input_scale, str):
            if input_scale != "bounds":
                raise ValueError(f"input_scale must be factors or 'bounds', got {input_scale!r}")
            input_scale = bounds_input_scale(space)
        body = MLPTorso(
            math.prod(shape), hidden_sizes, input_scale=input_scale, layer_norm=layer_norm
        )
        return body, body.out_features
    if input_scale is not None:
        raise ValueError(
            f"input_scale applies to the MLP torso (vector observations); observation shape "
            f"{shape} gets a CNN torso, which scales uint8 pixels by 1/255 itself"
        )
    if len(shape) == 3:
        return _build_cnn(shape, torso, channels_last, layer_norm)
    raise TypeError(
        f"observation_space {space!r} with shape {shape} is not supported by torso={torso!r}; "
        f"{_SUPPORTED}"
    )


def _vector_encoder(space: gym.Space) -> nn.Module:
    """One-hot codes for Discrete/MultiDiscrete, float features for Box/MultiBinary."""
    if isinstance(space, gym.spaces.Discrete):
        return OneHot([int(space.n)], [int(space.start)])
    if isinstance(space, gym.spaces.MultiDiscrete):
        return OneHot(space.nvec.reshape(-1).tolist(), space.start.reshape(-1).tolist())
    return FlatFloat(math.prod(space.shape))


def _is_image(space: gym.Space) -> bool:
    return isinstance(space, gym.spaces.Box) and len(space.shape) == 3


def _build_multi_input(
    entries: Sequence[tuple[str, gym.Space]],
    hidden_sizes: Sequence[int],
    torso: TorsoName,
    channels_last: bool | None,
    layer_norm: bool,
) -> tuple[nn.Module, int]:
    """A ``MultiInputTorso``: a CNN per 3-D Box entry, one MLP over the others' codes."""
    if torso != "auto":
        raise ValueError(
            f"a Dict/Tuple observation picks a torso per entry: torso must be 'auto', got {torso!r}"
        )
    images = [(name, space) for name, space in entries if _is_image(space)]
    vectors = [(name, space) for name, space in entries if not _is_image(space)]
    encoders = [_vector_encoder(space) for _, space in vectors]
    mlp = None
    features = 0
    if vectors:
        mlp = MLPTorso(sum(e.out_features for e in encoders), hidden_sizes, layer_norm=layer_norm)
        features += mlp.out_features
    cnns = []
    for _, space in images:
        cnn, size = _build_cnn(tuple(space.shape), "auto", channels_last, layer_norm)
        cnns.append(cnn)
        features += size
    body = MultiInputTorso(
        [n for n, _ in vectors], encoders, mlp, [n for n, _ in images], cnns, features
    )
    return body, features


def _build_cnn(
    shape: tuple[int, ...], torso: TorsoName, channels_last: bool | None, layer_norm: bool
) -> tuple[nn.Module, int]:
    """Return a CNN torso for a 3-D image shape (permuting HWC input) and its feature size."""
    if channels_last is None:
        channels_last = _is_channels_last(shape)
    if channels_last:
        height, width, channels = shape
    else:
        channels, height, width = shape
    if torso == "auto":
        torso = "nature" if min(height, width) >= 36 else "small"
    if torso == "nature":
        cnn: NatureCNN | SmallCNN = NatureCNN(channels, height, width, layer_norm)
    else:
        cnn = SmallCNN(channels, height, width, layer_norm)
    body = nn.Sequential(ChannelsFirst(), cnn) if channels_last else cnn
    return body, cnn.out_features
