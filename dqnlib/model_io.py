"""Save and load a trained Q-network with its config, safely (tensors + JSON, never pickles)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from dqnlib.config import Config, config_from_dict
from dqnlib.networks import build_q_network


def save_model(
    network: nn.Module, config: Config, path: str | Path, observation_space: gym.spaces.Box
) -> Path:
    """Write the network weights, the config and the observation space needed to rebuild it."""
    path = Path(path)
    meta = {
        "config": config.to_dict(),
        "observation_shape": list(observation_space.shape),
        "observation_dtype": str(observation_space.dtype),
        "n_actions": int(_n_actions(network, observation_space)),
    }
    torch.save({"state_dict": network.state_dict(), "meta": json.dumps(meta)}, path)
    return path


def _n_actions(network: nn.Module, observation_space: gym.spaces.Box) -> int:
    with torch.no_grad():
        sample = torch.as_tensor(observation_space.sample()[None])
        return int(network(sample).shape[-1])


def load_model(path: str | Path) -> tuple[nn.Module, Config]:
    """Rebuild the network saved by ``save_model`` and return it with its config.

    Uses ``torch.load(weights_only=True)``: a file holding anything but tensors and plain data
    is refused, and nothing in it is executed.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
        meta = json.loads(payload["meta"])
        state_dict = payload["state_dict"]
    except Exception as err:
        raise ValueError(f"{path} is not a dqnlib model file or is corrupt: {err}") from None
    config = config_from_dict(meta["config"])
    dtype = np.dtype(meta["observation_dtype"])
    space = gym.spaces.Box(
        low=0 if dtype == np.uint8 else -np.inf,
        high=255 if dtype == np.uint8 else np.inf,
        shape=tuple(meta["observation_shape"]),
        dtype=dtype,
    )
    nc = config.network
    network = build_q_network(
        space,
        meta["n_actions"],
        hidden_sizes=nc.hidden_sizes,
        dueling=nc.dueling,
        dueling_aggregator=nc.dueling_aggregator,
        torso=nc.torso,
        # The factors are a buffer in the state dict; any scale builds the buffer to load into
        # (the saved space's bounds are not kept, so "bounds" cannot be recomputed here).
        input_scale=None if nc.input_scale is None else 1.0,
    )
    network.load_state_dict(state_dict)
    return network.eval(), config
