"""The acting half of an agent: a Q-network and an exploration, nothing that learns."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from dqnlib.agents.hidden import HiddenStates
from dqnlib.exploration import Exploration, QValues, masked_greedy
from dqnlib.networks.noisy import noisy_layers
from dqnlib.networks.numpy_forward import ActingForward
from dqnlib.networks.recurrent import is_recurrent
from dqnlib.spaces import mask_of


class QActor:
    """Acts with a Q-network: epsilon-greedy (or any ``Exploration``) while collecting,
    greedy for evaluation and deployment. It is what a collector and an Ape-X actor hold.

    ``n_actions`` a sequence (MultiDiscrete actions, one count per dimension): the network
    gives ``[batch, branches, max count]`` (``BranchingHead``), acting takes the argmax per
    branch, and epsilon-greedy makes whole actions random, each branch's sub-action uniform
    over its real ones.

    Small MLP Q-networks are computed on the CPU in numpy, on views of the live parameters
    (``dqnlib.networks.numpy_forward``: the same actions as torch's forward), every other
    network through torch; ``numpy_acting=False`` keeps them all on torch. Noisy layers get a
    new sample before every acting step in train mode (one sample shared by the envs of that
    step).

    Args:
        q_network: The Q-network (any ``nn.Module``), moved to ``device``.
        n_actions: The number of actions (a Discrete space), or one count per dimension
            (MultiDiscrete).
        exploration: How ``act`` picks actions from the Q-values (e.g. ``EpsilonGreedy``); None:
            greedy.
        device: Where the network lives.
        numpy_acting: Whether acting and ``predict`` may compute small MLPs in numpy (CPU only).

    Raises:
        ValueError: If ``n_actions`` is below 1 (in any branch).
    """

    def __init__(
        self,
        q_network: nn.Module,
        n_actions: int | Sequence[int],
        *,
        exploration: Exploration | None = None,
        device: str | torch.device = "cpu",
        numpy_acting: bool = True,
    ) -> None:
        counts = [n_actions] if isinstance(n_actions, (int, np.integer)) else list(n_actions)
        if not counts or min(counts) < 1:
            raise ValueError(f"n_actions must be >= 1 (per branch), got {n_actions}")
        self.device = torch.device(device)
        self.q_network = q_network.to(self.device)
        self.exploration = exploration
        self.n_actions: int | tuple[int, ...] = (
            int(n_actions) if isinstance(n_actions, (int, np.integer)) else tuple(counts)
        )
        self._forward = ActingForward(self.device, numpy=numpy_acting)
        self._noisy = noisy_layers(self.q_network)
        self.recurrent = is_recurrent(self.q_network)
        hidden = lambda: HiddenStates(self.q_network, self.device, self._forward)  # noqa: E731
        self._hidden = hidden() if self.recurrent else None
        self._predict_hidden = hidden() if self.recurrent else None
        # MultiDiscrete actions: which sub-actions of each branch exist ([branches, width]).
        self._branch_actions = None
        if isinstance(self.n_actions, tuple):
            self._branch_actions = np.arange(max(counts)) < np.array(counts)[:, None]

    def _q_values(self, obs: Any, training: bool) -> torch.Tensor:
        if self.q_network.training != training:
            self.q_network.train(training)
        if training and self._noisy:
            for layer in self._noisy:
                layer.resample_noise()
        hidden = self._hidden if training else self._predict_hidden
        if hidden is not None:
            return hidden.step(obs, len(obs) if type(obs) is np.ndarray else _batch_size(obs))
        return self._forward(self.q_network, obs)

    def act(self, obs: Any, step: int, random_env_mask: np.ndarray | None = None) -> np.ndarray:
        """Actions for a batch of observations ``[num_envs, ...]``, with exploration (the
        network in train mode, as while collecting). An ``action_mask`` entry of the
        observations (``dqnlib.spaces``) limits every choice to the allowed actions.

        Args:
            obs: A batch of observations ``[num_envs, ...]``: an array, a structured array or a dict
                of per-entry arrays.
            step: The env step, for the exploration's schedule.
            random_env_mask: ``[num_envs]`` bool, True for the envs that play a fully random
                episode; None: none.

        Returns:
            int64 actions, ``[num_envs]`` (``[num_envs, branches]`` for MultiDiscrete actions).
        """
        mask = mask_of(obs)
        if self.exploration is None:
            return masked_greedy(self._q_values(obs, training=True), mask)
        n_envs = len(obs) if type(obs) is np.ndarray else _batch_size(obs)
        compute = lambda: self._q_values(obs, training=True)  # noqa: E731
        if self.recurrent:  # every env's state moves on, whatever the exploration picks
            q = compute()
            compute = lambda: q  # noqa: E731
        if self._branch_actions is not None:
            branches, width = self._branch_actions.shape
            real = np.broadcast_to(self._branch_actions, (n_envs, branches, width))
            q_values = QValues(compute, n_envs, width, mask=real, branches=branches)
        else:
            q_values = QValues(compute, n_envs, self.n_actions, mask=mask)
        return self.exploration.select(q_values, step, random_env_mask)

    @property
    def numpy_acting(self) -> bool:
        """Whether acting and ``predict`` may compute the network in numpy (see the class)."""
        return self._forward.numpy

    @numpy_acting.setter
    def numpy_acting(self, value: bool) -> None:
        self._forward.numpy = bool(value) and self.device.type == "cpu"

    def predict(self, obs: Any, episode_start: np.ndarray | None = None) -> np.ndarray:
        """Greedy actions for a batch of observations, the network in eval mode (no dropout,
        mean weights of noisy layers): for evaluation and deployment. Observations are an
        array, a structured array of a Dict/Tuple space (``ObservationLayout.encode``) or a
        dict of per-entry arrays; an ``action_mask`` entry limits the choice. A recurrent
        network carries ``predict``'s own state per row from call to call.

        Args:
            obs: A batch of observations ``[batch, ...]``.
            episode_start: ``[batch]`` bool, True for the rows whose episode starts at ``obs``
                (a recurrent network's state is reset there first); None: none.

        Returns:
            int64 greedy actions, ``[batch]`` (``[batch, branches]`` for MultiDiscrete actions).
        """
        if episode_start is not None:
            self.reset_predict(episode_start)
        return masked_greedy(self._q_values(obs, training=False), mask_of(obs))

    def reset_state(self, mask: np.ndarray | None = None) -> None:
        """Zero the acting states of the envs in ``mask`` (their episode starts); nothing for
        a feed-forward network.

        Args:
            mask: ``[num_envs]`` bool; None: every env.
        """
        if self._hidden is not None:
            self._hidden.reset(mask)

    def reset_predict(self, mask: np.ndarray | None = None) -> None:
        """Zero ``predict``'s states of the rows in ``mask``; nothing for a feed-forward
        network.

        Args:
            mask: ``[batch]`` bool; None: every row.
        """
        if self._predict_hidden is not None:
            self._predict_hidden.reset(mask)

    def recurrent_state(self, num_envs: int) -> np.ndarray | None:
        """A copy of the acting states the next ``act`` starts from (``[num_envs, state]``
        float32; what a sequence replay stores); None for a feed-forward network.

        Args:
            num_envs: The number of envs acted for.
        """
        return None if self._hidden is None else self._hidden.numpy(num_envs)

    def epsilon(self, step: int) -> float:
        """The exploration's epsilon at ``step`` (0 without exploration).

        Args:
            step: The env step.

        Returns:
            The epsilon at ``step``.
        """
        return 0.0 if self.exploration is None else float(self.exploration.epsilon(step))

    def random_env_mask(self, episode_indices: np.ndarray) -> np.ndarray | None:
        """Which envs play a fully random episode (None: none).

        Args:
            episode_indices: Each env's 0-based episode index, ``[num_envs]``.

        Returns:
            ``[num_envs]`` bool, or None when no env plays a random episode (no exploration, or one
                without random episodes).
        """
        if self.exploration is None:
            return None
        return self.exploration.random_env_mask(episode_indices)

    def state_dict(self) -> dict[str, Any]:
        """The network's weights, the exploration's state and a recurrent network's acting
        states (``hidden``; None for feed-forward)."""
        return {
            "q_network": self.q_network.state_dict(),
            "exploration": self.exploration.state_dict() if self.exploration else None,
            "hidden": None if self._hidden is None else self._hidden.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` saved (an agent's state dict fits too).

        Args:
            state: What ``state_dict()`` returned.
        """
        self.q_network.load_state_dict(state["q_network"])
        if self.exploration is not None and state.get("exploration") is not None:
            self.exploration.load_state_dict(state["exploration"])
        self.load_hidden(state.get("hidden"))

    def load_hidden(self, saved: Mapping[str, Any] | None) -> None:
        """Restore the acting states ``state_dict()["hidden"]`` saved (None: nothing).

        Args:
            saved: The saved states, or None.
        """
        if self._hidden is not None and saved is not None:
            self._hidden.load_state_dict(saved)


def _batch_size(obs: Any) -> int:
    """The batch size of a dict of per-entry arrays or a (structured) array."""
    return len(next(iter(obs.values()))) if isinstance(obs, Mapping) else len(obs)
