"""Shared by the picking tests: one scripted episode."""


def play(env, policy, seed: int, mode: str) -> tuple[bool, int]:
    """Play one episode of ``policy`` from ``mode``: (whether it succeeded, stuck steps)."""
    obs, _ = env.reset(seed=seed, options={"start_mode": mode})
    done, stuck = False, 0
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        stuck += info["stuck"]
        done = terminated or truncated
    return bool(info["is_success"]), stuck
