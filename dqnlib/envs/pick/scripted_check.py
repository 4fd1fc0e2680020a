"""Measure the scripted picker's success per start mode and the environment's speed.

python -m dqnlib.envs.pick.scripted_check --episodes 20
python -m dqnlib.envs.pick.scripted_check --speed --steps 3000
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dqnlib.envs.pick.env import PickEnv
from dqnlib.envs.pick.scripted import ScriptedPicker
from dqnlib.envs.pick.task import START_MODES


def scripted_success(episodes: int, seed: int = 0, env: PickEnv | None = None) -> dict[str, float]:
    """Fraction of ``episodes`` randomised episodes per start mode the scripted picker wins."""
    env = env or PickEnv()
    policy = ScriptedPicker.for_env(env)
    rates = {}
    for i, mode in enumerate(START_MODES):
        wins = 0
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + 1000 * i + episode, options={"start_mode": mode})
            terminated = truncated = False
            while not (terminated or truncated):
                obs, _, terminated, truncated, info = env.step(policy(obs))
            wins += bool(info["is_success"])
        rates[mode] = wins / episodes
    return rates


def steps_per_second(env: PickEnv, steps: int, seed: int = 0) -> float:
    """Environment steps per CPU second under uniformly random actions (resets included)."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(env.action_space.n, size=steps)
    env.reset(seed=seed)
    start = time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    return steps / (time.process_time() - start)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per start mode")
    parser.add_argument("--speed", action="store_true", help="measure steps/s instead")
    parser.add_argument("--steps", type=int, default=3000, help="steps per speed measurement")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.speed:
        vector = PickEnv()
        print(f"vector observation: {steps_per_second(vector, args.steps, args.seed):.0f} steps/s")
        image = PickEnv(observation="image")
        rate = steps_per_second(image, max(args.steps // 5, 1), args.seed)
        print(f"84x84 images ({'+'.join(image.image_spec.cameras)}): {rate:.0f} steps/s")
        image.close()
        return
    for mode, rate in scripted_success(args.episodes, args.seed).items():
        print(f"{mode:9s} scripted success {rate:.0%} of {args.episodes}")


if __name__ == "__main__":
    main()
