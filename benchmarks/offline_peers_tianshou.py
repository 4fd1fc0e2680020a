"""dqnlib's ``qr-cql`` against Tianshou's DiscreteCQL (CQL on QR-DQN, Tianshou's only discrete
CQL) on the weak CartPole dataset, same network, batch and quantiles, speed paired.

Same settings for both: a 256-256 MLP, batches of 64, 200 quantiles, the quantile Huber loss
(kappa 1), the logsumexp penalty of the quantiles' mean with weight 1, Adam at 1e-4 (eps
1e-8, Tianshou's per-tensor Adam; dqnlib at its default fused kernel), no gradient clipping,
a hard target copy every 500 updates, gamma 0.99, one torch thread. Speed: ``--speed-steps``
gradient steps per contender per round (Tianshou's ``update`` on its replay buffer, dqnlib's
training loop), ``--rounds`` rounds interleaved, the median of the per-round ratios. Score:
greedy return of 10 CartPole-v1 episodes after ``--steps`` gradient steps.

Tianshou installs into d3rlpy's venv (``benchmarks/offline_peers.py``) beside it:

    /tmp/peers-offline/bin/pip freeze | grep -iE "^(torch|numpy|gymnasium)=" > /tmp/pins.txt
    /tmp/peers-offline/bin/pip install tianshou -c /tmp/pins.txt
    PYTHONPATH=. /tmp/peers-offline/bin/python -m benchmarks.offline_peers_tianshou

writes ``benchmarks/results/offline_peers_tianshou.csv`` and ``offline_peers_tianshou.md``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmarks.offline_peers import DATASET, RESULTS, SETTINGS, greedy_score

OURS = [*SETTINGS, "network.head_args.quantiles=200", "agent.rule.args.alpha=1.0"]


def dqnlib_run(steps: int, seed: int) -> tuple[float, Any]:
    """(gradient steps per second, greedy action function) of dqnlib's ``qr-cql``."""
    from dqnlib import build_trainer
    from dqnlib.presets.offline import resolve_offline_config

    config = resolve_offline_config(
        DATASET, "CartPole-v1", "qr-cql", seed=seed, steps=steps, overrides=OURS
    )
    trainer = build_trainer(config, None, progress=False)
    trainer.run()
    network = trainer.agent.q_network.eval()

    def act(obs: np.ndarray) -> int:
        with torch.no_grad():
            return int(network(torch.as_tensor(obs[None], dtype=torch.float32)).argmax(1))

    return steps / trainer.state.train_seconds, act


def tianshou_buffer() -> Any:
    """The dataset's one-step transitions in a Tianshou ``ReplayBuffer``."""
    from tianshou.data import ReplayBuffer

    from dqnlib.offline.dataset import load_dataset

    episodes = load_dataset(DATASET).episodes
    cut = [e.truncations | ((np.arange(len(e)) == len(e) - 1) & ~e.terminations) for e in episodes]
    terminated = np.concatenate([e.terminations for e in episodes])
    truncated = np.concatenate(cut)
    return ReplayBuffer.from_data(
        obs=np.concatenate([e.observations[:-1] for e in episodes]).astype(np.float32),
        act=np.concatenate([e.actions for e in episodes]),
        rew=np.concatenate([e.rewards for e in episodes]).astype(np.float32),
        terminated=terminated,
        truncated=truncated,
        done=terminated | truncated,
        obs_next=np.concatenate([e.observations[1:] for e in episodes]).astype(np.float32),
    )


def tianshou_run(steps: int, seed: int, buffer: Any) -> tuple[float, Any]:
    """(gradient steps per second, greedy action function) of Tianshou's DiscreteCQL."""
    import gymnasium as gym
    from tianshou.algorithm.imitation.discrete_cql import DiscreteCQL
    from tianshou.algorithm.modelfree.qrdqn import QRDQNPolicy
    from tianshou.algorithm.optim import AdamOptimizerFactory
    from tianshou.data import Batch
    from tianshou.utils.net.common import Net
    from tianshou.utils.torch_utils import policy_within_training_step

    torch.manual_seed(seed)
    np.random.seed(seed)
    net = Net(state_shape=4, action_shape=2, hidden_sizes=[256, 256], num_atoms=200)
    policy = QRDQNPolicy(model=net, action_space=gym.spaces.Discrete(2))
    algo = DiscreteCQL(
        policy=policy,
        optim=AdamOptimizerFactory(lr=1e-4, eps=1e-8),
        min_q_weight=1.0,
        gamma=0.99,
        num_quantiles=200,
        target_update_freq=500,
    )
    started = time.perf_counter()
    with policy_within_training_step(policy):
        policy.train()
        for _ in range(steps):
            algo.update(buffer, 64)
    rate = steps / (time.perf_counter() - started)
    policy.eval()

    def act(obs: np.ndarray) -> int:
        with torch.no_grad():
            return int(policy(Batch(obs=obs[None].astype(np.float32), info={})).act[0])

    return rate, act


def main() -> None:
    """Make the dataset, time both interleaved, score both, write the results."""
    import pandas as pd

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--speed-steps", type=int, default=300)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        os.environ["MINARI_DATASETS_PATH"] = str(work / "datasets")
        from benchmarks.offline_learning import RECIPES, make_dataset

        data_mean = make_dataset(work, RECIPES["cartpole-weak"])
        buffer = tianshou_buffer()
        for r in range(args.rounds):
            ours = dqnlib_run(args.speed_steps, 100 + r)[0]
            theirs = tianshou_run(args.speed_steps, 100 + r, buffer)[0]
            rows.append({"kind": "speed", "round": r, "dqnlib": ours, "tianshou": theirs})
            print("speed", r, round(ours), round(theirs), flush=True)
        for seed in args.seeds:
            ours = greedy_score(dqnlib_run(args.steps, seed)[1], seed)
            theirs = greedy_score(tianshou_run(args.steps, seed, buffer)[1], seed)
            rows.append({"kind": "score", "round": seed, "dqnlib": ours, "tianshou": theirs})
            print("score", seed, ours, theirs, flush=True)
    frame = pd.DataFrame(rows)
    frame.to_csv(RESULTS / "offline_peers_tianshou.csv", index=False)
    speed, score = frame[frame.kind == "speed"], frame[frame.kind == "score"]
    ratio = statistics.median((speed.dqnlib / speed.tianshou).tolist())
    seeds = " ".join(map(str, args.seeds))
    lines = [
        "### CQL on QR-DQN: dqnlib and Tianshou on the weak CartPole dataset",
        "",
        f"Dataset mean return {data_mean:.1f}; same network (256-256), batch 64, 200 "
        "quantiles, penalty weight 1, Adam 1e-4, target copy every 500 updates, no clipping, "
        f"one torch thread. `PYTHONPATH=. /tmp/peers-offline/bin/python -m "
        f"benchmarks.offline_peers_tianshou --rounds {args.rounds} --speed-steps "
        f"{args.speed_steps} --steps {args.steps} --seeds {seeds}`",
        "",
        "| measure | gradient steps | dqnlib | tianshou | dqnlib / tianshou (paired) |",
        "|---|---|---|---|---|",
        f"| gradient steps per second | {args.speed_steps:,} per round | "
        f"{speed.dqnlib.median():.0f} | {speed.tianshou.median():.0f} | {ratio:.2f} |",
        f"| greedy return | {args.steps:,} | {score.dqnlib.mean():.1f} | "
        f"{score.tianshou.mean():.1f} | {(score.dqnlib / score.tianshou).median():.2f} |",
    ]
    (RESULTS / "offline_peers_tianshou.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
