"""What each replay of the partitioned-memory experiment costs per gradient step, in CPU time.

The learning runs' wall-clock columns are measured on a shared machine and move with its load;
this measures the cost the replay adds in isolation. Each condition's agent (built from the
same config as in ``partitioned_memory``) gets the same 20,000 random-policy CartPole
transitions, then ``agent.update()`` is timed with ``time.process_time`` (this process's CPU
time, so other processes' load does not count) in interleaved rounds; the table gives the
median over rounds of CPU microseconds per update, split into sampling and the rest.

python -m examples.thesis.replay_cost --rounds 7 --updates 300
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import pandas as pd
import torch
from examples.thesis.partitioned_memory import EXPERIMENT

from dqnlib.builders import build_agent
from dqnlib.presets import resolve_config
from dqnlib.replay import NStepInlet
from examples.thesis.common import COMMON, OUT, STEPS

FILL = 20_000


def random_transitions(count: int, seed: int = 0) -> list[tuple[np.ndarray, ...]]:
    """``count`` single-env CartPole steps of a uniformly random policy (with the resets)."""
    env = gym.make("CartPole-v1")
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    steps = []
    for _ in range(count):
        action = int(rng.integers(2))
        next_obs, reward, terminated, truncated, _ = env.step(action)
        steps.append((obs, action, reward, next_obs, terminated, truncated))
        obs = env.reset()[0] if terminated or truncated else next_obs
    return steps


def build_filled_agents(steps):
    """One agent per condition, each replay holding the same transitions."""
    env = gym.make("CartPole-v1")
    agents = {}
    for condition in EXPERIMENT.conditions:
        config = resolve_config(
            "CartPole-v1", condition.preset, steps=STEPS, overrides=[*COMMON, *condition.overrides]
        )
        agent = build_agent(config, env.observation_space, env.action_space)
        inlet = NStepInlet(agent.replay, n_step=config.returns.n_step, gamma=config.returns.gamma)
        for obs, action, reward, next_obs, terminated, truncated in steps:
            inlet.add(
                obs[None], np.array([action]), np.array([reward]), next_obs[None],
                np.array([terminated]), np.array([truncated]),
            )  # fmt: skip
        agents[condition.name] = agent
    return agents


def cpu_seconds(fn, repeats: int) -> float:
    start = time.process_time()
    for _ in range(repeats):
        fn()
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds")
    parser.add_argument("--updates", type=int, default=300, help="updates timed per round")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)  # what build_trainer does for the learning runs
    torch.manual_seed(0)
    agents = build_filled_agents(random_transitions(FILL))
    rows = []
    for round_index in range(args.rounds):
        for name, agent in agents.items():
            update = cpu_seconds(lambda a=agent: a.update(step=FILL), args.updates)
            sample = cpu_seconds(lambda a=agent: a.replay.sample(a.batch_size, FILL), args.updates)
            rows.append({"condition": name, "round": round_index,
                         "update_us": 1e6 * update / args.updates,
                         "sample_us": 1e6 * sample / args.updates})  # fmt: skip
    raw = pd.DataFrame(rows)
    table = raw.groupby("condition", sort=False)[["update_us", "sample_us"]].median()
    table["rest_of_update_us"] = table["update_us"] - table["sample_us"]
    table["update_vs_uniform"] = table["update_us"] / table.loc["uniform", "update_us"]
    table = table.reset_index().rename(
        columns={
            "update_us": "CPU us per update",
            "sample_us": "CPU us per sample",
            "rest_of_update_us": "CPU us rest of update",
            "update_vs_uniform": "update cost vs uniform",
        }
    )
    OUT.mkdir(parents=True, exist_ok=True)
    raw.to_csv(OUT / "replay_cost_rounds.csv", index=False, float_format="%.4g")
    table.to_csv(OUT / "replay_cost_summary.csv", index=False, float_format="%.4g")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))


if __name__ == "__main__":
    main()
