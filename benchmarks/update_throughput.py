"""Update throughput: gradient steps/s on the CartPole 4-256-256-2 network, batch 64.

Contenders: dqnlib ``DQNAgent.update()`` (samples from its replay), SB3 ``DQN.train()`` (samples
from its replay), and the plain-torch floor (online forward, target forward, Huber loss,
backward, Adam step on a batch already in tensors). Vanilla DQN targets everywhere, as SB3's.

Each runs as its users get it by default (dqnlib: fused Adam, denormals flushed, as
``build_trainer`` sets; SB3: torch's Adam, denormals kept) and, to separate the library from
the CPU setting, also with the other denormal mode.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.budgets import Budget
from benchmarks.harness import Comparison, Contender, Measurement, Trial, require
from benchmarks.harness import timed_rate as _rate
from benchmarks.replay_data import BATCH_SIZE, OBS_DIM, make_transitions

HIDDEN = (256, 256)
LEARNING_RATE = 2.3e-3  # the rl-baselines3-zoo CartPole-v1 value; it does not change the cost
FILL = 10_000  # transitions in each replay before timing
MAX_GRAD_NORM = 10.0  # SB3 DQN's default max_grad_norm, applied by every contender


def _mlp():
    import torch
    from torch import nn

    torch.manual_seed(0)
    return nn.Sequential(
        nn.Linear(OBS_DIM, HIDDEN[0]), nn.ReLU(),
        nn.Linear(HIDDEN[0], HIDDEN[1]), nn.ReLU(),
        nn.Linear(HIDDEN[1], 2),
    )  # fmt: skip


def _flushing(flush: bool, trial: Trial) -> Trial:
    """`trial` run with denormals flushed to zero (or kept), restoring the mode after."""

    def run(round_index: int) -> Measurement:
        import torch

        torch.set_flush_denormal(flush)
        try:
            return trial(round_index)
        finally:
            torch.set_flush_denormal(False)

    return run


def floor_step(
    online: Any, target: Any, optimizer: Any, batch: tuple, compiled: bool = False
) -> Callable[[], None]:
    """One plain-torch DQN update on a ready batch (obs, action [B, 1], reward, discount,
    next_obs): target forward, online forward, Huber loss, backward, clip at 10, Adam
    (``compiled``: the loss through ``torch.compile``)."""
    import torch
    import torch.nn.functional as F

    obs, action, reward, discount, next_obs = batch

    def td_loss() -> Any:
        with torch.no_grad():
            y = reward + discount * target(next_obs).max(dim=1).values
        q = online(obs).gather(1, action).squeeze(1)
        return F.smooth_l1_loss(q, y)

    loss_of = torch.compile(td_loss) if compiled else td_loss

    def step() -> None:
        loss = loss_of()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(online.parameters(), MAX_GRAD_NORM)
        optimizer.step()

    return step


def torch_floor(
    updates: int, fused: bool, flush: bool, compiled: bool = False
) -> Callable[[], Trial]:
    """The floor: the same computation with no replay, no bookkeeping. ``compiled``: the
    loss (both forwards, the Huber loss, and through AOTAutograd its backward) under
    ``torch.compile`` (inductor, default mode), compiled in the untimed setup."""

    def setup() -> Trial:
        import torch

        torch.set_flush_denormal(flush)  # the compile's warm-up steps run in the trial's mode
        online = _mlp()
        target = copy.deepcopy(online).requires_grad_(False)
        optimizer = torch.optim.Adam(online.parameters(), lr=LEARNING_RATE, fused=fused)
        data = make_transitions(BATCH_SIZE)
        obs, next_obs = torch.from_numpy(data.obs), torch.from_numpy(data.next_obs)
        action = torch.from_numpy(data.action).unsqueeze(1)
        reward = torch.from_numpy(data.reward)
        discount = torch.from_numpy(0.99 * (1 - data.terminated.astype(np.float32)))

        batch = (obs, action, reward, discount, next_obs)
        step = floor_step(online, target, optimizer, batch, compiled)
        if compiled:
            for _ in range(3):
                step()  # compiles (tens of seconds on 2 cores), untimed
        torch.set_flush_denormal(False)

        def trial(_: int) -> Measurement:
            def body() -> None:
                for _ in range(updates):
                    step()

            return Measurement({"updates_per_s": _rate(updates, body)})

        return _flushing(flush, trial)

    return setup


def fill_sb3(model: Any) -> None:
    """Silence an SB3 model's logger and put ``FILL`` random transitions in its replay."""
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, [""]))
    data = make_transitions(FILL)
    done = data.terminated.astype(np.float32)
    for i in range(FILL):
        model.replay_buffer.add(
            data.obs[i : i + 1], data.next_obs[i : i + 1], data.action[i : i + 1, None],
            data.reward[i : i + 1], done[i : i + 1], [{}],
        )  # fmt: skip


def sb3_train(updates: int, flush: bool) -> Callable[[], Trial]:
    """SB3 ``DQN.train(gradient_steps=updates, batch_size=64)`` with net_arch [256, 256]."""

    def setup() -> Trial:
        require("stable_baselines3")
        import gymnasium as gym
        from stable_baselines3 import DQN

        model = DQN(
            "MlpPolicy",
            gym.make("CartPole-v1"),
            learning_rate=LEARNING_RATE,
            batch_size=BATCH_SIZE,
            buffer_size=100_000,
            learning_starts=0,
            policy_kwargs={"net_arch": list(HIDDEN)},
            seed=0,
            device="cpu",
        )
        fill_sb3(model)

        def trial(_: int) -> Measurement:
            return Measurement(
                {"updates_per_s": _rate(updates, lambda: model.train(updates, BATCH_SIZE))}
            )

        return _flushing(flush, trial)

    return setup


def dqnlib_update(
    updates: int,
    flush: bool,
    double: bool = False,
    fuse_online: bool = False,
    hidden: tuple[int, ...] = HIDDEN,
) -> Callable[[], Trial]:
    """dqnlib ``DQNAgent.update()``: sample 64 from a uniform replay, DQN target (``double``:
    Double DQN's, ``fuse_online``: its two online forwards as one), Huber, Adam."""

    def setup() -> Trial:
        require("dqnlib.agents")
        import gymnasium as gym
        import torch

        from benchmarks.replay_ours import fill_bulk, make_buffer
        from dqnlib.agents import DQNAgent
        from dqnlib.math.targets import DoubleDQNTarget, DQNTarget
        from dqnlib.networks import build_q_network
        from dqnlib.rules import TDRule
        from dqnlib.target_update import HardUpdate

        torch.manual_seed(0)
        space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        network = build_q_network(space, 2, hidden_sizes=hidden)
        rule = TDRule(DoubleDQNTarget() if double else DQNTarget(), fuse_online=fuse_online)
        replay = make_buffer(100_000)
        fill_bulk(replay, make_transitions(FILL))
        agent = DQNAgent(
            network,
            2,
            replay,
            optimizer=torch.optim.Adam(network.parameters(), lr=LEARNING_RATE, fused=True),
            update_rule=rule,
            target_updater=HardUpdate(1_000),
            batch_size=BATCH_SIZE,
            grad_clip_norm=MAX_GRAD_NORM,
        )

        def trial(_: int) -> Measurement:
            def body() -> None:
                for step in range(updates):
                    agent.update(step)

            return Measurement({"updates_per_s": _rate(updates, body)})

        return _flushing(flush, trial)

    return setup


def comparisons(budget: Budget) -> list[Comparison]:
    """The update-throughput comparison at the size of `budget`."""
    n = budget.updates
    return [
        Comparison(
            "update_throughput",
            "Gradient steps/s, CartPole 4-256-256-2 MLP, batch 64, CPU. dqnlib and SB3 include "
            "sampling from their replay; the floors start from a ready batch. `dqnlib` and `sb3` "
            "run as their users get them (dqnlib: fused Adam, denormals flushed; SB3: torch's "
            "Adam, denormals kept); the `-flush`/`-no-flush` rows swap only the denormal mode.",
            {"updates_per_s": "gradient steps/s"},
            [
                Contender("dqnlib", dqnlib_update(n, flush=True)),
                Contender("dqnlib-no-flush", dqnlib_update(n, flush=False)),
                Contender("sb3", sb3_train(n, flush=False)),
                Contender("sb3-flush", sb3_train(n, flush=True)),
                Contender("torch-floor-fused-adam-flush", torch_floor(n, fused=True, flush=True)),
                Contender("torch-floor-fused-adam", torch_floor(n, fused=True, flush=False)),
                Contender("torch-floor", torch_floor(n, fused=False, flush=False)),
                *(
                    [Contender("torch-floor-compiled", torch_floor(n, True, True, compiled=True))]
                    if budget.compile_update
                    else []
                ),
            ],
            reference="dqnlib",
        ),
        Comparison(
            "double_update",
            "Gradient steps/s of dqnlib's Double DQN update (the default rule), its two online "
            "forwards (obs, next_obs) run as two calls or fused into one (`TDRule(fuse_online="
            "True)`), on the CartPole 4-256-256-2 MLP and a 4-64-64-2 one; batch 64, as above.",
            {"updates_per_s": "gradient steps/s"},
            [
                Contender("double-256", dqnlib_update(n, True, double=True)),
                Contender("double-fused-256", dqnlib_update(n, True, True, fuse_online=True)),
                Contender("double-64", dqnlib_update(n, True, True, hidden=(64, 64))),
                Contender("double-fused-64", dqnlib_update(n, True, True, True, hidden=(64, 64))),
            ],
            reference="double-256",
        ),
    ]
