"""Save and load a trained Q-network with its config, safely (tensors + JSON, never pickles).

model.pt records how the network was made: the built-in network's settings, or the registered
factory's name and args (``config.network``). ``load_model`` rebuilds it from that record, on
torch's meta device first, so that a file whose weights disagree with its record is refused
before anything is allocated. A registered name resolves only against modules already
imported: nothing is imported because the file says so.
"""

from __future__ import annotations

import json
import math
import os
import warnings
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from dqnlib import registry
from dqnlib.builders.named import OBJECT
from dqnlib.builders.parts import MAX_PARAMETERS
from dqnlib.config import Config, ConfigError, NetworkConfig, PartSpec, config_from_dict
from dqnlib.networks.branching import branch_counts
from dqnlib.registry.imports import module_name
from dqnlib.spaces import (
    ObservationLayout,
    SpaceError,
    as_tensors,
    observation_layout,
    space_from_record,
    space_record,
)


class ModelFileError(ValueError):
    """A model file is missing, corrupt, or cannot be rebuilt here; the message says why."""


def save_model(
    network: nn.Module,
    config: Config,
    path: str | Path,
    observation_space: gym.Space,
    record: dict[str, Any] | None = None,
) -> Path:
    """Write the network weights, the config and the observation space needed to rebuild it
    (plus ``record``: notes about the weights, e.g. the update a divergence stop restored).
    ``observation_cast`` records the entries whose dtype is cast on the way in (float64
    -> float32). The file is written atomically: a crash leaves the old one or the whole
    new one.

    Args:
        network: The Q-network.
        config: The run's config (``config.network`` records how to rebuild the network).
        path: The file to write (replaced atomically).
        observation_space: The env's single observation space.
        record: Extra JSON-able notes stored in the file's metadata; None: none.

    Returns:
        ``path``, as a ``Path``.

    Raises:
        OSError: If the file cannot be written (named; the old file stays as it was).

    Warns:
        UserWarning: When the network was given as an object (``config.network`` records
            ``object:...``): no config rebuilds it, so the file records that loading it needs
            ``load_model(path, network=...)``.
    """
    import io

    from dqnlib._version import __version__
    from dqnlib.run.checkpoint import atomic_write

    path = Path(path)
    layout = observation_layout(observation_space)
    meta = {
        "dqnlib": __version__,
        "config": config.to_dict(),
        "observation_space": space_record(observation_space),
        "observation_cast": layout.cast,
        "n_actions": _n_actions(network, layout),
        **(record or {}),
    }
    meta["needs_imports"] = _needed_for_play(config)
    given = _given_as_object(config)
    if given is not None:
        meta["loading"] = f"needs network=: the network was given as an object ({given})"
        warnings.warn(
            f"{path}: the network was given as an object ({given}); load the file with "
            f"dqnlib.model_io.load_model({str(path)!r}, network=a {given.rsplit('.', 1)[-1]})",
            stacklevel=2,
        )
    if isinstance(observation_space, gym.spaces.Box):  # what 0.1.0 readers look for
        meta["observation_shape"] = list(observation_space.shape)
        meta["observation_dtype"] = str(observation_space.dtype)
    buffer = io.BytesIO()
    torch.save({"state_dict": network.state_dict(), "meta": json.dumps(meta)}, buffer)
    try:
        atomic_write(path, buffer.getvalue())
    except OSError as err:  # a full disk, a file-size limit: name the file, the old one stays
        reason = err.strerror or str(err)
        raise OSError(f"could not write {path} ({reason}); the file there is as it was") from None
    return path


def _n_actions(network: nn.Module, layout: ObservationLayout) -> int | list[int]:
    """The network's action count, or per-branch counts (its real, finite outputs per
    branch) for branching Q-values ``[batch, D, N]``."""
    was_training = network.training
    network.eval()
    with torch.no_grad():
        q_values = network(as_tensors(layout.encode_one(layout.space.sample())))
    network.train(was_training)
    if q_values.dim() == 3:
        return branch_counts(q_values)
    return int(q_values.shape[-1])


def _read(path: Path) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    if not zipfile.is_zipfile(path):  # torch's format; anything else gives torch's oddities
        link = f" (a link to {os.readlink(path)})" if path.is_symlink() else ""
        raise ModelFileError(
            f"{path}{link} is not a dqnlib model file or is corrupt: it is not a whole zip "
            "archive, as torch's files are"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        meta = json.loads(payload["meta"])
        state_dict = payload["state_dict"]
        if not isinstance(meta, dict) or not isinstance(state_dict, dict):
            raise TypeError("its metadata or weights are not mappings")
    except Exception as err:  # torch raises many kinds for a bad file
        reason = str(err).splitlines()[0] if str(err).strip() else type(err).__name__
        if "weights_only" in reason or "Unsupported global" in reason:
            reason = "it holds Python objects, which dqnlib never unpickles"
        raise ModelFileError(f"{path} is not a dqnlib model file or is corrupt: {reason}") from None
    return meta, state_dict


def _space(meta: dict[str, Any]) -> gym.Space:
    if "observation_space" in meta:
        return space_from_record(meta["observation_space"])
    dtype = np.dtype(meta["observation_dtype"])  # a file of dqnlib 0.1.0 / 0.2.0
    return gym.spaces.Box(
        low=0 if dtype == np.uint8 else -np.inf,
        high=255 if dtype == np.uint8 else np.inf,
        shape=tuple(meta["observation_shape"]),
        dtype=dtype,
    )


def _build(config: Config, space: gym.Space, n_actions: int) -> nn.Module:
    from dqnlib.builders import build_network

    nc = config.network
    if isinstance(nc, NetworkConfig) and nc.input_scale is not None:
        # The factors are a buffer in the state dict; any scale builds the buffer to load into
        # (the saved space's bounds are not kept, so "bounds" cannot be recomputed here).
        config.network = NetworkConfig(**{**nc.__dict__, "input_scale": 1.0})
    try:
        return build_network(config, space, n_actions)
    finally:
        config.network = nc


def read_record(path: str | Path) -> Config:
    """The config a model file records, without building its network.

    Args:
        path: A model file.

    Returns:
        Its config.

    Raises:
        FileNotFoundError: If there is no file at ``path``.
        ModelFileError: If the file is not a model file, is corrupt, or its config cannot be read.
    """
    path = Path(path)
    meta, _ = _read(path)
    try:
        return config_from_dict(meta["config"])
    except (ConfigError, KeyError, TypeError) as err:
        raise ModelFileError(f"{path}: its record cannot be read: {err}") from None


def load_model(path: str | Path, network: nn.Module | None = None) -> tuple[nn.Module, Config]:
    """Rebuild the network saved by ``save_model`` (or load the weights into ``network``) and
    return it (in eval mode) with its config.

    Uses ``torch.load(weights_only=True)``: a file holding anything but tensors and plain data
    is refused, and nothing in it is executed. Files written by dqnlib 0.1.0 load too. A
    network that was given to ``build_trainer`` as an object has no config to rebuild it: pass
    one of the same architecture as ``network``.

    Args:
        path: A model file.
        network: The module to load the weights into (its tensors must have the file's names
            and shapes); None: the network the file's config describes.

    Returns:
        The network (in eval mode, on the CPU) and its config.

    Raises:
        FileNotFoundError: If there is no file at ``path``.
        ModelFileError: If the file is corrupt, its record cannot be read or rebuilt (an
            unregistered network factory, say), or its weights do not fit the network the record
            describes.
    """
    path = Path(path)
    meta, state_dict = _read(path)
    try:
        config = config_from_dict(meta["config"])
        space, n_actions = _space(meta), _read_n_actions(meta["n_actions"])
    except (ConfigError, KeyError, TypeError, ValueError, SpaceError) as err:
        raise ModelFileError(f"{path}: its record cannot be read: {err}") from None
    if network is not None:
        _check_shapes(path, network, state_dict, "the network given")
        network.load_state_dict(state_dict)
        return network.eval(), config
    given = _given_as_object(config)
    if given is not None:
        raise ModelFileError(
            f"{path}: its network was given as an object ({given}), which no config rebuilds: "
            f"pass one, load_model(path, network=...)"
        )
    try:
        with torch.device("meta"):
            shell = _build(config, space, n_actions)
    except ConfigError as err:
        raise ModelFileError(f"{path}: cannot rebuild its network: {err}") from None
    _check_shapes(path, shell, state_dict)
    network = _build(config, space, n_actions)
    network.load_state_dict(state_dict)
    return network.eval(), config


def _read_n_actions(value: Any) -> int | tuple[int, ...]:
    if isinstance(value, list):
        return tuple(int(n) for n in value)
    return int(value)


def _needed_for_play(config: Config) -> list[str]:
    """The ``--import`` modules greedy play needs: those that registered the env or the
    network (an update rule's or exploration's module is not)."""
    owners = set()
    try:
        entry = gym.spec(config.env_id).entry_point
        owners.add(entry.split(":")[0] if isinstance(entry, str) else entry.__module__)
    except gym.error.Error:
        pass  # an id no registry knows here: the record keeps every module
    spec = config.network
    if isinstance(spec, PartSpec) and spec.name in registry.names("network"):
        owners.add(registry.lookup("network", spec.name).__module__)
    names = {module_name(form): form for form in config.imports}
    return [
        form
        for name, form in names.items()
        if any(owner == name or owner.startswith(name + ".") for owner in owners)
    ]


def needed_imports(path: str | Path) -> list[str] | None:
    """The ``--import`` modules a model file's greedy play needs (the env's and the network's);
    None for a file of 0.2.0 or before, which did not record them (every module of the run).

    Args:
        path: A model file.

    Raises:
        FileNotFoundError: If there is no file at ``path``.
        ModelFileError: If the file is not a model file or is corrupt.
    """
    meta, _ = _read(Path(path))
    needs = meta.get("needs_imports")
    return None if needs is None else [str(form) for form in needs]


def _given_as_object(config: Config) -> str | None:
    """The import path of a network given as an object (the config cannot rebuild it)."""
    spec = config.network
    if isinstance(spec, PartSpec) and spec.name.startswith(OBJECT):
        return spec.name.removeprefix(OBJECT)
    return None


def _check_shapes(
    path: Path,
    shell: nn.Module,
    state_dict: dict[str, torch.Tensor],
    what: str = "the network its record describes",
) -> None:
    """The file's tensors must be exactly those of ``shell``."""
    expected = {k: tuple(v.shape) for k, v in shell.state_dict().items()}
    size = sum(math.prod(shape) for shape in expected.values())
    if size > MAX_PARAMETERS:
        raise ModelFileError(f"{path}: its record describes a network of {size:,} values")
    found = {k: tuple(v.shape) for k, v in state_dict.items() if isinstance(v, torch.Tensor)}
    for name in sorted(set(expected) | set(found)):
        if expected.get(name) != found.get(name):
            raise ModelFileError(
                f"{path}: tensor {name} has shape {found.get(name)} in the file but "
                f"{expected.get(name)} in {what}"
            )
