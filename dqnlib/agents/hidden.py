"""The recurrent state an actor carries per env: zero at each episode's start, advanced by
every acting step."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.networks.numpy_forward import NUMPY_MAX_BATCH, ActingForward
from dqnlib.networks.numpy_recurrent import NumpyRecurrentStep
from dqnlib.spaces import as_tensors


class HiddenStates:
    """One state row per env for a recurrent network (``RecurrentQNetwork``).

    The rows are created as zeros for the first batch seen (and anew when the batch size
    changes: another set of envs); ``reset(mask)`` zeroes the rows of envs whose episode
    starts, ``step`` computes Q-values and advances every row: in numpy
    (``NumpyRecurrentStep``, in place on the rows' memory, which the CPU tensor shares) where
    ``forward`` allows it and has a rule for the network, as feed-forward acting does, else
    through torch.

    Args:
        network: The recurrent network (``state_size``, ``step``).
        device: Where the states live (the network's device).
        forward: Whose ``numpy`` flag says whether the numpy path may be used; None: a CPU
            ``ActingForward``'s (on for a CPU device).
    """

    def __init__(
        self, network: nn.Module, device: torch.device, forward: ActingForward | None = None
    ) -> None:
        self.network, self.device = network, device
        self.forward = ActingForward(device) if forward is None else forward
        self.state: torch.Tensor | None = None
        self._array: np.ndarray | None = None  # `state`'s memory, while it is a CPU tensor
        self._fast: NumpyRecurrentStep | None = None
        self._checked: nn.Module | None = None  # the network `_fast` was looked up for

    def _numpy_step(self, obs: Any) -> NumpyRecurrentStep | None:
        plain = type(obs) is np.ndarray and obs.dtype.names is None and obs.ndim >= 2
        if not (self.forward.numpy and plain and len(obs) <= NUMPY_MAX_BATCH):
            return None
        fast = self._fast
        if self._checked is self.network and (fast is None or fast.current()):
            return fast
        self._fast, self._checked = NumpyRecurrentStep.of(self.network), self.network
        return self._fast

    def _rows(self, batch: int) -> torch.Tensor:
        if self.state is None or self.state.shape[0] != batch:
            self._set(torch.zeros(batch, self.network.state_size, device=self.device))
        return self.state

    def _set(self, state: torch.Tensor | None) -> None:
        self.state, self._array = state, None
        if state is not None and state.device.type == "cpu" and state.dtype == torch.float32:
            self.state = state.contiguous()
            self._array = self.state.numpy()

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the states of the envs in ``mask`` (None: all, and forget the batch size).

        Args:
            mask: ``[batch]`` bool, True for the envs whose episode starts; None: all.
        """
        if mask is None or self.state is None:
            self._set(None)
            return
        starts = np.asarray(mask, dtype=bool)
        if self._array is not None:
            self._array[starts] = 0.0
            return
        keep = torch.as_tensor(~starts, device=self.device)
        self._set(self.state * keep.unsqueeze(1).to(self.state.dtype))

    def step(self, obs: Any, batch: int) -> torch.Tensor:
        """The Q-values of a batch of observations; every env's state moves one step on.

        Args:
            obs: Encoded observations ``[batch, ...]`` (array, structured array or dict).
            batch: The number of envs.

        Returns:
            Q-values ``[batch, n_actions]`` (no gradients).
        """
        state = self._rows(batch)
        if self._array is not None:
            fast = self._numpy_step(obs)
            if fast is not None:
                return torch.from_numpy(fast.step_(obs, self._array))
        with torch.no_grad():
            q_values, new = self.network.step(as_tensors(obs, self.device), state)
        self._set(new)
        return q_values

    def numpy(self, batch: int) -> np.ndarray:
        """A copy of the states the next ``step`` starts from, ``[batch, state_size]`` float32.

        Args:
            batch: The number of envs (zeros for a new set of envs).
        """
        return self._rows(batch).cpu().numpy().copy()

    def state_dict(self) -> dict[str, Any]:
        """The states (None before the first step)."""
        return {"state": None if self.state is None else self.state.cpu().clone()}

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore ``state_dict()``.

        Args:
            saved: What ``state_dict()`` returned.
        """
        state = saved.get("state")
        self._set(None if state is None else state.to(self.device).clone())
