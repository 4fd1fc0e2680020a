"""dqnlib's discrete CQL and BC against d3rlpy's DiscreteCQL and DiscreteBC on the same
dataset, network and batch.

Both learn from the weak CartPole dataset of ``benchmarks/offline_learning.py`` (made here
the same way) with the same settings: a 256-256 MLP, batches of 64, Adam at 1e-4 with eps
1e-8, no gradient clipping, gamma 0.99, one torch thread; CQL: Double DQN's Huber TD loss
plus the logsumexp penalty, alpha 1, a hard target copy every 500 updates; BC: the
cross-entropy to the dataset's action (d3rlpy's logit penalty beta set to 0). dqnlib runs its
presets with its default fused Adam kernel (one kernel for every parameter; d3rlpy's
``AdamFactory`` offers none) and, beside it, with the unfused one (``agent.fused_adam=false``,
torch's per-tensor loop, as d3rlpy's). Speed: each contender runs ``--speed-steps`` gradient
steps through its own training loop, interleaved over ``--rounds`` rounds (the median of the
per-round ratios). Score: each trains ``--steps`` gradient steps per seed, then plays 10
greedy episodes of CartPole-v1 (the same start states for all).

d3rlpy goes in its own venv. Its install pulls gymnasium 1.0 into the venv, older than
dqnlib needs (``gymnasium.vector.AutoresetMode``), so that copy is removed again and the
system's gymnasium shows through (d3rlpy runs with it):

    python -m venv --system-site-packages /tmp/peers-offline
    /tmp/peers-offline/bin/pip install -c .ci/constraints.txt d3rlpy==2.8.1
    /tmp/peers-offline/bin/pip uninstall -y gymnasium
    PYTHONPATH=. /tmp/peers-offline/bin/python -m benchmarks.offline_peers

writes ``benchmarks/results/offline_peers.csv`` and ``offline_peers.md``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

RESULTS = Path(__file__).resolve().parent / "results"
DATASET = "cartpole/weak-v0"
SETTINGS = [
    "network.hidden_sizes=[256,256]",
    "train.batch_size=64",
    "agent.lr=1e-4",
    "agent.grad_clip_norm=null",
    "agent.target_update_period=500",
    "eval.every_steps=0",
    "checkpoint.every_steps=0",
    "divergence.action=off",
    "early_stop.source=train",
]


def greedy_score(act: Any, seed: int) -> float:
    """The mean return of 10 greedy episodes of CartPole-v1 from ``seed``'s start states."""
    env = gym.make("CartPole-v1")
    returns = []
    for i in range(10):
        obs, _ = env.reset(seed=1_000_000 + seed * 100 + i)
        done, total = False, 0.0
        while not done:
            obs, reward, terminated, truncated, _ = env.step(int(act(obs)))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def dqnlib_run(
    preset: str, steps: int, seed: int, extra: tuple[str, ...] = ()
) -> tuple[float, Any]:
    """(gradient steps per second, greedy action function) of dqnlib's ``preset``."""
    from dqnlib import build_trainer
    from dqnlib.presets.offline import resolve_offline_config

    config = resolve_offline_config(
        DATASET, "CartPole-v1", preset, seed=seed, steps=steps, overrides=[*SETTINGS, *extra]
    )
    trainer = build_trainer(config, None, progress=False)
    trainer.run()
    network = trainer.agent.q_network.eval()

    def act(obs: np.ndarray) -> int:
        with torch.no_grad():
            return int(network(torch.as_tensor(obs[None], dtype=torch.float32)).argmax(1))

    return steps / trainer.state.train_seconds, act


def d3rlpy_dataset() -> Any:
    """The Minari dataset as a d3rlpy ``MDPDataset`` (terminations and truncations kept)."""
    from d3rlpy.dataset import MDPDataset

    from dqnlib.offline.dataset import load_dataset

    data = load_dataset(DATASET)
    observations = np.concatenate([e.observations[:-1] for e in data.episodes])
    return MDPDataset(
        observations=observations.astype(np.float32),
        actions=np.concatenate([e.actions for e in data.episodes]),
        rewards=np.concatenate([e.rewards for e in data.episodes]).astype(np.float32),
        terminals=np.concatenate([e.terminations for e in data.episodes]).astype(np.float32),
        timeouts=np.concatenate(
            [e.truncations | (np.arange(len(e)) == len(e) - 1) & ~e.terminations
             for e in data.episodes]
        ).astype(np.float32),
    )  # fmt: skip


def d3rlpy_run(method: str, steps: int, seed: int, dataset: Any) -> tuple[float, Any]:
    """(gradient steps per second, greedy action function) of d3rlpy's DiscreteCQL
    (``method`` "cql") or DiscreteBC ("bc", its logit penalty beta 0: cross-entropy only, as
    dqnlib's)."""
    import d3rlpy
    from d3rlpy.algos import DiscreteBCConfig, DiscreteCQLConfig
    from d3rlpy.logging import NoopAdapterFactory
    from d3rlpy.models.encoders import VectorEncoderFactory
    from d3rlpy.optimizers import AdamFactory

    d3rlpy.seed(seed)
    common = {
        "batch_size": 64,
        "learning_rate": 1e-4,
        "optim_factory": AdamFactory(eps=1e-8),
        "encoder_factory": VectorEncoderFactory(hidden_units=[256, 256]),
    }
    if method == "cql":
        config = DiscreteCQLConfig(gamma=0.99, target_update_interval=500, alpha=1.0, **common)
    else:
        config = DiscreteBCConfig(beta=0.0, **common)
    algo = config.create(device="cpu:0")
    started = time.perf_counter()
    algo.fit(
        dataset,
        n_steps=steps,
        n_steps_per_epoch=steps,
        show_progress=False,
        logger_adapter=NoopAdapterFactory(),
        save_interval=10**9,
    )
    rate = steps / (time.perf_counter() - started)
    return rate, lambda obs: algo.predict(obs[None].astype(np.float32))[0]


CONTENDERS = {
    "dqnlib cql": lambda steps, seed, data: dqnlib_run("cql", steps, seed),
    "dqnlib cql (unfused Adam)": lambda steps, seed, data: dqnlib_run(
        "cql", steps, seed, ("agent.fused_adam=false",)
    ),
    "d3rlpy DiscreteCQL": lambda steps, seed, data: d3rlpy_run("cql", steps, seed, data),
    "dqnlib bc": lambda steps, seed, data: dqnlib_run("bc", steps, seed),
    "d3rlpy DiscreteBC": lambda steps, seed, data: d3rlpy_run("bc", steps, seed, data),
}
PAIRS = [
    ("dqnlib cql", "d3rlpy DiscreteCQL"),
    ("dqnlib cql (unfused Adam)", "d3rlpy DiscreteCQL"),
    ("dqnlib bc", "d3rlpy DiscreteBC"),
]


def main() -> None:
    """Make the dataset, time every contender interleaved, score them, write the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--speed-steps", type=int, default=1000)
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
        dataset = d3rlpy_dataset()
        for r in range(args.rounds):
            for name, run in CONTENDERS.items():
                rate = run(args.speed_steps, 100 + r, dataset)[0]
                rows.append({"kind": "speed", "round": r, "contender": name, "value": rate})
                print("speed", r, name, round(rate), flush=True)
        for seed in args.seeds:
            for name, run in CONTENDERS.items():
                if "unfused" in name:
                    continue
                score = greedy_score(run(args.steps, seed, dataset)[1], seed)
                rows.append({"kind": "score", "round": seed, "contender": name, "value": score})
                print("score", seed, name, score, flush=True)
    write(rows, data_mean, args)


def write(rows: list[dict[str, Any]], data_mean: float, args: Any) -> None:
    """The CSV of every measurement and the markdown summary (per pair: the median of the
    per-round speed ratios, and the ratio of the mean scores)."""
    import pandas as pd

    frame = pd.DataFrame(rows)
    frame.to_csv(RESULTS / "offline_peers.csv", index=False)
    speed = frame[frame.kind == "speed"].pivot(index="round", columns="contender", values="value")
    score = frame[frame.kind == "score"].pivot(index="round", columns="contender", values="value")
    seeds = " ".join(map(str, args.seeds))
    lines = [
        "### Offline DQN: dqnlib and d3rlpy on the weak CartPole dataset",
        "",
        f"Dataset mean return {data_mean:.1f}; same network (256-256), batch 64, Adam 1e-4 "
        "(eps 1e-8), no clipping, one torch thread; CQL: Double DQN's Huber loss, alpha 1, "
        "target copy every 500 updates; BC: cross-entropy only (d3rlpy's beta 0). dqnlib at "
        "its default fused Adam kernel (d3rlpy's AdamFactory has none), and unfused beside it. "
        f"Speed: {args.speed_steps:,} gradient steps per contender per round, {args.rounds} "
        "rounds interleaved, the median of the per-round ratios. Score: greedy return of 10 "
        f"episodes after {args.steps:,} gradient steps, seeds {seeds}. "
        f"`PYTHONPATH=. /tmp/peers-offline/bin/python -m benchmarks.offline_peers --rounds "
        f"{args.rounds} --speed-steps {args.speed_steps} --steps {args.steps} --seeds {seeds}`",
        "",
        "| dqnlib | peer | dqnlib gradient steps/s | peer gradient steps/s | speed ratio "
        "(paired) | dqnlib score | peer score | score ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for ours, theirs in PAIRS:
        ratio = statistics.median((speed[ours] / speed[theirs]).tolist())
        mine = score[ours].mean() if ours in score else float("nan")
        peer = score[theirs].mean()
        cells = f"{mine:.1f} | {peer:.1f} | {mine / peer:.2f}" if mine == mine else "- | - | -"
        lines.append(
            f"| {ours} | {theirs} | {speed[ours].median():.0f} | {speed[theirs].median():.0f} | "
            f"{ratio:.2f} | {cells} |"
        )
    (RESULTS / "offline_peers.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
