"""``dqnlib offline`` (learn from a Minari dataset) and ``dqnlib dataset`` (record a run's
policy into one)."""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path
from typing import Any

from dqnlib.cli.common import CLIError, add_imports, import_modules, positive


def _env_of(dataset: str, given: str | None) -> tuple[str, dict[str, Any]]:
    """The env id the run evaluates on (the dataset's, or ``--env`` when it names none) and
    the env kwargs its recording used."""
    from dqnlib.offline.dataset import PROVENANCE_KEY, env_id_of, read_metadata

    metadata = read_metadata(dataset)
    named = env_id_of(metadata)
    provenance = metadata.get(PROVENANCE_KEY)
    kwargs = provenance.get("env_kwargs", {}) if isinstance(provenance, dict) else {}
    if named is None and given is None:
        raise CLIError(f"dataset {dataset} names no environment: give --env ENV_ID")
    if named is not None and given is not None and given != named:
        raise CLIError(
            f"dataset {dataset} was recorded on {named}; --env is for datasets that name none "
            f"(got --env {given})"
        )
    return named or given, kwargs if isinstance(kwargs, dict) else {}


def _default_run_dir(dataset: str, preset: str, seed: int) -> Path:
    """runs/offline-<the id, or the directory's name>-<preset>-s<seed>-<time>."""
    path = Path(dataset)
    label = (path.parent if path.name == "data" else path).name if path.is_dir() else dataset
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", label)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"offline-{name.strip('_')}-{preset}-s{seed}-{stamp}"


def cmd_offline(args: argparse.Namespace) -> int:
    """``dqnlib offline DATASET``: train on a local Minari dataset for ``--steps`` gradient
    steps, evaluating greedily on its env; the run directory, logs, checkpoints and outputs
    are an online run's (``dqnlib train --resume RUN_DIR`` continues it).

    Args:
        args: The parsed command line.

    Returns:
        The exit code, as ``dqnlib train``'s.

    Raises:
        CLIError: If the dataset names no env and no ``--env`` is given, or ``--env``
            disagrees with the env it names.
    """
    from dqnlib.cli.train import start_run
    from dqnlib.presets.offline import resolve_offline_config

    imports = import_modules(args.imports or [])
    env_id, env_kwargs = _env_of(args.dataset, args.env)
    overrides = [f"env_kwargs={json.dumps(env_kwargs)}"] if env_kwargs else []
    config = resolve_offline_config(
        args.dataset,
        env_id,
        args.preset,
        seed=args.seed,
        steps=args.steps,
        overrides=[*overrides, *(args.set or [])],
    )
    config.imports = imports
    if args.run_dir:
        run_dir = Path(args.run_dir)
    else:
        run_dir = _default_run_dir(args.dataset, args.preset, config.seed)
    progress = False if args.no_progress else None
    return start_run(args, run_dir, config, progress)


def cmd_dataset(args: argparse.Namespace) -> int:
    """``dqnlib dataset RUN_DIR``: record the run's network, epsilon-greedy, or export its
    replay (``--from-replay``), into a new Minari dataset (under ``MINARI_DATASETS_PATH``)
    with the run's provenance in its metadata.

    Args:
        args: The parsed command line.

    Returns:
        0.

    Raises:
        CLIError: If the run directory does not exist, or the options mix the two ways.
    """
    from dqnlib.offline.export import export_replay
    from dqnlib.offline.record import record_policy

    import_modules(args.imports or [])
    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise CLIError(f"run directory {run_dir} does not exist")
    if args.from_replay:
        if args.episodes is not None or args.epsilon is not None or args.best:
            raise CLIError(
                "--from-replay exports the replay: --episodes, --epsilon and --best "
                "are for recording the policy"
            )
        recording = export_replay(run_dir, args.out)
        print(
            f"exported {recording.steps} transitions ({recording.episodes} episodes) from the "
            f"replay of {run_dir} -> {args.out} ({recording.path})"
        )
        return 0
    if args.episodes is None or args.epsilon is None:
        raise CLIError("give --episodes N and --epsilon E (or --from-replay)")
    recording = record_policy(
        run_dir,
        args.out,
        episodes=args.episodes,
        epsilon=args.epsilon,
        seed=args.seed,
        best=args.best,
    )
    print(
        f"recorded {recording.episodes} episodes ({recording.steps} steps, mean return "
        f"{recording.mean_return:.1f}) with epsilon {args.epsilon} -> {args.out} "
        f"({recording.path})"
    )
    return 0


def add_offline_commands(sub: Any) -> None:
    """Add ``offline`` and ``dataset`` to the CLI's subcommands.

    Args:
        sub: The subparsers of the ``dqnlib`` parser.
    """
    from dqnlib.presets.offline import offline_presets

    offline = sub.add_parser(
        "offline",
        help="train on a Minari dataset (offline DQN: CQL, BC, BCQ, REM) and evaluate on its env",
        description="Train on a local Minari dataset. Config = defaults < offline preset < "
        "--seed/--steps < --set; steps are gradient steps.",
    )
    offline.add_argument(
        "dataset", help="a dataset id (under MINARI_DATASETS_PATH) or a dataset's directory"
    )
    offline.add_argument(
        "--preset", default="cql", choices=offline_presets(), help="the method (default cql)"
    )
    offline.add_argument(
        "--steps", type=int, help="gradient steps (env steps for offline-to-online)"
    )
    offline.add_argument("--seed", type=int, help="seed of every random part (default 0)")
    offline.add_argument(
        "--env", help="the env to evaluate on, for a dataset that names none (a registered id)"
    )
    offline.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a config field, e.g. --set agent.rule.args.alpha=4 (repeatable)",
    )
    offline.add_argument(
        "--run-dir", help="output directory (default runs/offline-<dataset>-<preset>-s<seed>-<t>)"
    )
    offline.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_imports(offline)
    offline.set_defaults(func=cmd_offline, resume=None)

    dataset = sub.add_parser(
        "dataset",
        help="record a trained run's policy (epsilon-greedy), or export its replay, into a "
        "Minari dataset",
        description="Record RUN_DIR's model.pt playing its env epsilon-greedily (--episodes, "
        "--epsilon), or export its latest checkpoint's replay (--from-replay), into a new "
        "Minari dataset under MINARI_DATASETS_PATH, the run's provenance in its metadata.",
    )
    dataset.add_argument("run_dir", help="a finished run's directory")
    dataset.add_argument("--episodes", type=positive, help="episodes to record")
    dataset.add_argument("--epsilon", type=float, help="probability of a random action per step")
    dataset.add_argument(
        "--from-replay",
        action="store_true",
        help="export the latest checkpoint's replay (one-step transitions) instead of recording",
    )
    dataset.add_argument("--out", required=True, help="the new dataset's id, e.g. cartpole/weak-v0")
    dataset.add_argument("--seed", type=int, default=0, help="seeds the env and random actions")
    dataset.add_argument("--best", action="store_true", help="record model_best.pt")
    add_imports(dataset)
    dataset.set_defaults(func=cmd_dataset)
