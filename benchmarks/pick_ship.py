"""Turn a picking benchmark run's network into the policy dqnlib ships, with its card.

Reads the TorchScript that ``python -m benchmarks.picking ... --export-dir DIR`` wrote for a
seed (a file this machine wrote, so loading it is safe), rebuilds the same network from the
run's recorded config, checks that both give the same Q-values, evaluates the greedy policy
on fresh starts (seeds the benchmark's evaluations never used) and writes
``dqnlib/policies/files/<name>.pt`` (``save_model``: tensors and JSON only) and the card.

    python -m benchmarks.pick_ship --export DIR/picking_v1_1m_seed1.pt \
        --results benchmarks/results/picking_v1_1m --seed 1
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import torch

FRESH_SEEDS = 900_000  # evaluation seeds far from the benchmark's (its seed * 10,000 + i)


def _final_rows(results: Path, seed: int) -> dict[str, dict[str, str]]:
    with open(results.with_suffix(".csv"), newline="", encoding="utf-8") as handle:
        rows = [row for row in csv.DictReader(handle) if int(row["seed"]) == seed]
    last = max(int(row["step"]) for row in rows)
    return {row["start_mode"]: row for row in rows if int(row["step"]) == last}


def _command_line(arguments: dict) -> str:
    """The benchmark's options as a command line (the ones it was run with)."""
    parts = []
    for key, value in arguments.items():
        if value in (None, False, [], "") or key in ("out", "speed_steps"):
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            parts.append(flag)
        elif isinstance(value, list):
            parts.append(" ".join([flag, *map(str, value)]))
        else:
            parts.append(f"{flag} {value}")
    return " ".join(parts)


def fresh_success(policy, episodes: int, env=None) -> dict[str, float]:
    """Greedy success per start mode over ``episodes`` fresh starts each (in ``env``, a
    default ``PickEnv`` when None)."""
    from dqnlib.envs.pick import START_MODES, PickEnv

    env = env or PickEnv()
    out = {}
    for index, mode in enumerate(START_MODES):
        wins = 0
        for episode in range(episodes):
            obs, _ = env.reset(seed=FRESH_SEEDS + 1000 * index + episode,
                               options={"start_mode": mode})  # fmt: skip
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(policy(obs))
                done = terminated or truncated
            wins += bool(info["is_success"])
        out[mode] = wins / episodes
    return out


def main(argv: list[str] | None = None) -> None:
    """Rebuild, check, evaluate and write the shipped policy."""
    from dqnlib.builders import build_agent
    from dqnlib.config import config_from_dict
    from dqnlib.envs import PICK_ID
    from dqnlib.envs.pick import PickEnv
    from dqnlib.export import load_torchscript
    from dqnlib.policies.shipped import POLICY_DIR, PolicyCard, ShippedPolicy, write_policy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--export", type=Path, required=True, help="the seed's TorchScript")
    parser.add_argument("--results", type=Path, required=True, help="results path, no suffix")
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--name", default="vector")
    parser.add_argument("--episodes", type=int, default=50, help="fresh starts per mode")
    parser.add_argument("--out", type=Path, default=POLICY_DIR)
    args = parser.parse_args(argv)

    record = json.loads(args.results.with_suffix(".json").read_text(encoding="utf-8"))
    config = config_from_dict({**record["config_first_seed"], "seed": args.seed})
    env = PickEnv()
    network = build_agent(config, env.observation_space, env.action_space, 1).q_network
    module, meta = load_torchscript(args.export)
    weights = module.state_dict()
    buffers = dict(network.named_buffers())  # a trace keeps non-persistent buffers too
    extra = set(weights) - set(network.state_dict())
    if not extra <= set(buffers):
        raise SystemExit(f"{args.export}: weights {sorted(extra)} are not this network's")
    network.load_state_dict({k: v for k, v in weights.items() if k not in extra})
    network.eval()
    probe = torch.as_tensor(np.stack([env.reset(seed=s)[0] for s in range(32)]))
    with torch.no_grad():
        torch.testing.assert_close(network(probe), module(probe))
    final = _final_rows(args.results, args.seed)
    trained = {
        "command": "python -m benchmarks.picking " + _command_line(record["argv"]),
        "seed": args.seed,
        "env_steps": int(meta.get("step", max(int(r["step"]) for r in final.values()))),
        "preset": "dueling-ddqn-startmodes",
        "benchmark_success": {mode: float(row["success"]) for mode, row in final.items()},
    }
    card = PolicyCard.for_env(env, name=args.name, env_id=PICK_ID, trained=trained, success={})
    policy = ShippedPolicy(network, card)
    success = fresh_success(policy, args.episodes)
    card = PolicyCard(**{**card.__dict__, "success": {
        "per_start_mode": success, "episodes_per_mode": args.episodes,
        "first_seed": FRESH_SEEDS}})  # fmt: skip
    path = write_policy(network, config, card, env, args.out)
    print(f"wrote {path} and its .pt: fresh success {success}")


if __name__ == "__main__":
    main()
