"""Greedy evaluation of a policy on a (non-vector) gymnasium environment."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
import torch

from dqnlib.agents.hidden import HiddenStates
from dqnlib.networks.numpy_forward import ActingForward
from dqnlib.networks.recurrent import is_recurrent
from dqnlib.spaces import action_offset, mask_of, observation_layout

Policy = Callable[[np.ndarray], np.ndarray]


def greedy_policy(network: torch.nn.Module) -> Policy:
    """The greedy policy of a Q-network (put in eval mode), honouring ``action_mask`` entries;
    small MLPs run in numpy (``dqnlib.networks.numpy_forward``), as the agent acts. A
    recurrent network's policy carries a state per row from call to call, and its ``reset()``
    (which ``evaluate`` calls before each episode) starts it anew.

    Args:
        network: The Q-network; put in eval mode, it computes on the device of its parameters.

    Returns:
        A function from a batch of encoded observations to int64 greedy actions.
    """
    from dqnlib.exploration import masked_greedy

    network.eval()
    tensor = next(iter([*network.parameters(), *network.buffers()]), None)
    device = torch.device("cpu" if tensor is None else tensor.device)
    if is_recurrent(network):
        return RecurrentPolicy(network, device)
    forward = ActingForward(device)

    def policy(obs: np.ndarray) -> np.ndarray:
        return masked_greedy(forward(network, obs), mask_of(obs))

    return policy


class RecurrentPolicy:
    """The greedy policy of a recurrent Q-network: a state per row, carried from call to
    call; ``reset()`` zeroes them (a new episode).

    Args:
        network: The recurrent network (in eval mode).
        device: Where it computes.
    """

    def __init__(self, network: torch.nn.Module, device: torch.device) -> None:
        self.states = HiddenStates(network, device)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        from dqnlib.exploration import masked_greedy

        return masked_greedy(self.states.step(obs, len(obs)), mask_of(obs))

    def reset(self) -> None:
        """Start every row's state anew."""
        self.states.reset()


def evaluate(
    policy: Policy,
    env: gym.Env,
    episodes: int,
    seed: int | None = None,
    reset: Callable[[], None] | None = None,
) -> list[float]:
    """Undiscounted returns of ``episodes`` episodes of ``policy`` (a batch -> actions function).

    The first reset takes ``seed`` and later resets continue its random stream, so the same seed
    gives the same start states. Observations reach the policy encoded as in training
    (``ObservationLayout.encode``, a batch of one); the policy's action indices 0..n-1 are
    shifted to a ``Discrete(start=s)`` (or ``MultiDiscrete``) action space's values.
    ``reset`` is called before each episode: a recurrent policy's state starts anew there
    (``QActor.reset_predict``; None: the policy's own ``reset``, as ``greedy_policy`` gives a
    recurrent network).

    Args:
        policy: A function from a batch of observations to actions (e.g.
            ``greedy_policy(network)``).
        env: A single (non-vector) gymnasium environment.
        episodes: How many episodes to play.
        seed: The seed of the first reset; None: unseeded.
        reset: Called before each episode (a recurrent policy's state reset); None: the
            policy's ``reset`` if it has one, else nothing.

    Returns:
        Each episode's undiscounted return, in order.

    Raises:
        ValueError: If ``episodes`` < 1.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if reset is None:
        reset = getattr(policy, "reset", None)
    layout = observation_layout(env.observation_space)
    start = action_offset(env.action_space)
    start = 0 if start is None else start
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        if reset is not None:
            reset()
        total, done = 0.0, False
        while not done:
            action = policy(layout.encode_one(obs))[0] + start
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def evaluate_batched(
    policy: Policy, envs: Sequence[gym.Env], episodes: int, seed: int | None = None
) -> list[float]:
    """``evaluate`` over several envs at once: each step, one policy call on the batch of every
    env still playing (a CNN's forward costs about as much for 20 rows as for one).

    Env ``i`` plays episodes ``i, i + k, i + 2k, ...`` (``k = len(envs)``); its first reset
    takes ``seed + i`` and its later resets continue that stream, so the same seed gives the
    same episodes. Only a policy without state fits (a recurrent one's ``reset`` would start
    every row anew at one env's episode end).

    Args:
        policy: A function from a batch of observations to actions (``greedy_policy``'s).
        envs: Single (non-vector) envs of one task, at least one.
        episodes: How many episodes to play in all.
        seed: The first env's first seed; None: unseeded.

    Returns:
        Each episode's undiscounted return, in episode order.

    Raises:
        ValueError: If ``episodes`` < 1, ``envs`` is empty or the policy has a ``reset``.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not envs:
        raise ValueError("envs must hold at least one env")
    if getattr(policy, "reset", None) is not None:
        raise ValueError("evaluate_batched needs a policy without state; use evaluate")
    layout = observation_layout(envs[0].observation_space)
    start = action_offset(envs[0].action_space) or 0
    returns = [0.0] * episodes
    playing: dict[int, int] = {}  # env index -> the episode it plays
    observations: dict[int, object] = {}
    for i, env in enumerate(envs[:episodes]):
        observations[i], _ = env.reset(seed=None if seed is None else seed + i)
        playing[i] = i
    while playing:
        rows = sorted(playing)
        batch = np.concatenate([layout.encode_one(observations[i]) for i in rows])
        for i, action in zip(rows, policy(batch), strict=True):
            obs, reward, terminated, truncated, _ = envs[i].step(action + start)
            returns[playing[i]] += float(reward)
            observations[i] = obs
            if terminated or truncated:
                playing[i] += len(envs)
                if playing[i] < episodes:
                    observations[i], _ = envs[i].reset()
                else:
                    del playing[i]
    return returns
