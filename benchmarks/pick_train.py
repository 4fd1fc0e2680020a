"""Train the picking policy under ``randomisation="standard"`` in resumable chunks, and record it.

Each chunk runs ``dqnlib train`` to a new total of env steps (the first starts the run, the next
ones resume it from its newest checkpoint), so a run that outlives a session goes on in the next
one. The run directory (checkpoints, the model) stays outside git; what is committed is the
record ``benchmarks/results/pick_train_<tag>.json``: the command, the run directory, the steps
its newest checkpoint holds, and with ``--evaluate`` the greedy success per start mode of the
``model.pt`` the last finished chunk wrote, on the shipped policy's fresh starts, under
``standard`` and without randomisation.

    python -m benchmarks.pick_train --run-dir /path/outside/git --chunk 250000   # start/resume
    python -m benchmarks.pick_train --run-dir /path/outside/git                  # record only
    python -m benchmarks.pick_train --run-dir /path/outside/git --evaluate      # + success

Run it at low priority on a shared machine (``nice -n 19``); torch uses one thread. The
divergence guard's ``reward_bound`` is the success bonus after ``reward_scale`` (10): left to
its robust estimate (the 0.99 quantile of the rewards, the small approach terms), it stopped
a first run at 70,000 steps when Q-values rightly neared the bonus.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
TRAIN = [
    "dqnlib/Pick-v1",
    "--preset", "dueling-ddqn-startmodes",
    "--seed", "1",
    "--set", "train.learning_starts=2000",
    "--set", "torch_threads=1",
    "--set", "checkpoint.every_steps=25000",
    "--set", "checkpoint.keep=2",
    "--set", "eval.every_steps=50000",
    "--set", "eval.episodes=30",
    "--set", "divergence.reward_bound=10",
    "--set", 'env_kwargs={"randomisation": "standard"}',
]  # fmt: skip


def chunk(run_dir: Path, total: int) -> None:
    """Train ``run_dir`` to ``total`` env steps: a new run, or the old one resumed."""
    if (run_dir / "checkpoints").is_dir():
        args = ["--resume", str(run_dir)]
    else:
        args = [*TRAIN, "--run-dir", str(run_dir)]
    command = [sys.executable, "-m", "dqnlib", "train", *args, "--steps", str(total)]
    subprocess.run([*command, "--no-progress"], check=True, env={**os.environ})


def progress(run_dir: Path) -> dict:
    """The steps the run's newest checkpoint holds, where it is, and the steps of the model the
    last finished chunk wrote."""
    marks = sorted((run_dir / "checkpoints").glob("ckpt-*.json"))
    newest = json.loads(marks[-1].read_text()) if marks else None
    summary = run_dir / "summary.json"  # written when a chunk ends, beside its model.pt
    return {
        "model_env_steps": json.loads(summary.read_text())["env_steps"] if summary.is_file() else 0,
        "run_dir": str(run_dir),
        "command": "python -m dqnlib train " + " ".join(TRAIN),
        "newest_checkpoint": str(marks[-1].with_suffix(".pt")) if marks else None,
        "steps_done": newest["step"] if newest else 0,
        "checkpoint_written": newest["written"] if newest else None,
    }


def evaluate(run_dir: Path, episodes: int) -> dict:
    """The run's model's success per start mode under ``standard`` and without randomisation."""
    from benchmarks.pick_ship import fresh_success
    from dqnlib.envs.pick import PickEnv
    from dqnlib.evaluation import greedy_policy
    from dqnlib.model_io import load_model

    network, _ = load_model(run_dir / "model.pt")
    greedy = greedy_policy(network)

    def policy(observation) -> int:
        import numpy as np

        return int(greedy(np.asarray(observation, np.float32)[None])[0])

    return {
        "episodes_per_mode": episodes,
        "standard": fresh_success(policy, episodes, PickEnv(randomisation="standard")),
        "none": fresh_success(policy, episodes, PickEnv()),
    }


def main(argv: list[str] | None = None) -> None:
    """Run a chunk if asked, then write the record."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run-dir", type=Path, required=True, help="outside git")
    parser.add_argument("--chunk", type=int, default=0, help="train to this many env steps")
    parser.add_argument("--evaluate", action="store_true", help="measure the run's model")
    parser.add_argument("--episodes", type=int, default=50, help="fresh starts per mode")
    parser.add_argument("--tag", default="standard")
    args = parser.parse_args(argv)
    if args.chunk < 0 or args.episodes < 1:
        parser.error("--chunk must be >= 0 and --episodes >= 1")
    if args.chunk:
        chunk(args.run_dir, args.chunk)
    record = progress(args.run_dir)
    if args.evaluate:
        record["success"] = evaluate(args.run_dir, args.episodes)
    path = RESULTS / f"pick_train_{args.tag}.json"
    path.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
