"""Measure the shipped picking policy again and write its card with the environment it was
measured in (``description.describe``), keeping how it was trained.

The success on a card is what the policy does in the picking env of this dqnlib: after a change
of the env (physics, limits) the card is remeasured here, on the same fresh starts as when it
was shipped, so that it never states a success the code no longer gives.

    python -m benchmarks.pick_card [--name vector] [--episodes 50]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess

from benchmarks.pick_ship import FRESH_SEEDS, fresh_success


def main(argv: list[str] | None = None) -> None:
    """Evaluate the shipped policy on fresh starts and rewrite its card."""
    from dqnlib import __version__
    from dqnlib.envs.pick import PickEnv
    from dqnlib.envs.pick.description import describe
    from dqnlib.model_io import load_model
    from dqnlib.policies.shipped import POLICY_DIR, PolicyCard, ShippedPolicy

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--name", default="vector")
    parser.add_argument("--episodes", type=int, default=50, help="fresh starts per mode")
    args = parser.parse_args(argv)

    card_path = POLICY_DIR / f"{args.name}.json"
    card = PolicyCard(**json.loads(card_path.read_text(encoding="utf-8")))
    network, _ = load_model(POLICY_DIR / f"{args.name}.pt")
    success = fresh_success(ShippedPolicy(network, card), args.episodes)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, check=False).stdout.strip()  # fmt: skip
    card = dataclasses.replace(
        card,
        environment=describe(PickEnv()),
        success={
            "per_start_mode": success,
            "episodes_per_mode": args.episodes,
            "first_seed": FRESH_SEEDS,
            "measured_with": f"dqnlib {__version__} ({commit or 'no git'})",
        },
    )
    card_path.write_text(json.dumps(card.__dict__, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {card_path}: fresh success {success}")


if __name__ == "__main__":
    main()
