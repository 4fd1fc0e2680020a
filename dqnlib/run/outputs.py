"""What a run leaves in its directory besides its logs: ``model.pt`` (the final networks),
``episodes.png`` and ``summary.json`` when it ends, and ``model_best.pt`` (the best evaluated
networks) as it goes; the same for a run started from Python or from the command line."""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path
from typing import Any

from torch import nn

from dqnlib.model_io import save_model
from dqnlib.run.checkpoint import atomic_write
from dqnlib.training.callbacks import EarlyStopping, EvalCallback
from dqnlib.training.divergence import DivergenceGuard, parameters_finite
from dqnlib.training.hooks import EvalResult
from dqnlib.training.trainer import Trainer
from dqnlib.visual.plots import plot_runs

LOGS = ("episodes", "updates", "eval", "events", "throughput")


def _normalized_best(trainer: Trainer, best: EvalResult | None) -> dict[str, float]:
    """``best_normalized``: the best evaluation's normalised score, when the trainer's
    ``eval_columns`` give one (an offline run on a dataset with reference scores)."""
    if best is None or trainer.eval_columns is None:
        return {}
    found = trainer.eval_columns(best).get("normalized_return")
    return {} if found is None else {"best_normalized": found}


def finish_run(trainer: Trainer, run_dir: Path) -> dict[str, Any]:
    """Write ``run_dir``'s model.pt, episodes.png (when an episode finished) and summary.json.

    model.pt holds the final networks, or the healthy ones of the divergence guard (restored
    by a stop, or the last healthy snapshot of a run that ended over the bound; its record
    names the update, ``healthy_update``); networks with non-finite parameters are never
    written (model.pt stays as it was, with a warning). ``start_seconds`` is a Ray run's
    start (Ray, its actors and shards, until the first round); None for runs with nothing
    to start.

    Args:
        trainer: The trainer whose run just ended.
        run_dir: The run directory.

    Returns:
        The summary written to summary.json.
    """
    state = trainer.state
    network, restored = _final_network(trainer)
    space = trainer.env.single_observation_space
    if network is None:
        warnings.warn(
            f"model.pt not written: the final networks hold non-finite parameters and no "
            f"healthy snapshot exists (divergence.action is off); {run_dir / 'model.pt'} "
            "is as it was",
            stacklevel=2,
        )
    else:
        save_model(network, trainer.config, run_dir / "model.pt", space,
                   record={"healthy_update": restored})  # fmt: skip
    figure = plot_runs([run_dir], run_dir / "episodes.png") if state.episodes else None
    solved = [c.summary() for c in trainer.callbacks if isinstance(c, EarlyStopping)]
    files = {f"{name}.csv": run_dir / f"{name}.csv" for name in LOGS}
    files = {name: path for name, path in files.items() if path.exists()}
    files["config.json"] = run_dir / "config.json"
    if (run_dir / "model.pt").is_file():
        files["model.pt"] = run_dir / "model.pt"
    best = next((c.best for c in trainer.callbacks if isinstance(c, EvalCallback)), None)
    if best is not None and (run_dir / "model_best.pt").is_file():
        files["model_best.pt"] = run_dir / "model_best.pt"
    if figure is not None:
        files["plot"] = figure
    if (run_dir / "checkpoints").is_dir():
        files["checkpoints"] = run_dir / "checkpoints"
    summary = {
        "env_steps": state.step,
        "episodes": state.episodes,
        "updates": trainer.agent.num_updates,
        "train_seconds": state.train_seconds,
        "eval_seconds": state.eval_seconds,
        "solved": next((line for line in solved if line), None),
        "stop_reason": state.stop_reason,
        "healthy_update": restored,
        "best_step": None if best is None else best.step,
        "best_mean": None if best is None else best.mean,
        **_normalized_best(trainer, best),
        # a Ray run's start (Ray and its processes up, until the first round); others: None
        "start_seconds": getattr(trainer.source, "start_seconds", None),
        "files": {name: str(path) for name, path in files.items()},
    }
    atomic_write(run_dir / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    return summary


def save_best(trainer: Trainer, result: EvalResult, run_dir: Path) -> None:
    """Write the networks of a new best evaluation to ``run_dir/model_best.pt`` (its record:
    ``best_step``, ``best_mean``).

    Args:
        trainer: The trainer (its agent's online network is saved).
        result: The evaluation.
        run_dir: The run directory.
    """
    space = trainer.env.single_observation_space
    save_model(trainer.agent.q_network, trainer.config, run_dir / "model_best.pt", space,
               record={"best_step": result.step, "best_mean": result.mean})  # fmt: skip


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """The summary as the command line prints it.

    Args:
        summary: What ``finish_run`` returned.
    """
    lines = [
        f"done: {summary['env_steps']} steps, {summary['episodes']} episodes, "
        f"{summary['updates']} updates in {summary['train_seconds']:.1f} s "
        f"(+{summary['eval_seconds']:.1f} s evaluating)"
    ]
    if summary["solved"]:
        lines.append(summary["solved"])
    if summary["stop_reason"]:
        lines.append(f"stopped early: {summary['stop_reason']}")
    files = summary["files"]
    lines += [f"  {name:13s} {files[name]}" for name in files if name.endswith(".csv")]
    lines.append(f"  {'config.json':13s} {files['config.json']}")
    lines.append(f"  {'model.pt':13s} {files.get('model.pt', 'not written (non-finite networks)')}")
    if "model_best.pt" in files:
        where = f"best evaluation, {summary['best_mean']:.1f} at env step {summary['best_step']}"
        lines.append(f"  {'model_best.pt':13s} {files['model_best.pt']} ({where})")
    lines.append(f"  {'plot':13s} {files.get('plot', 'none (no episode finished)')}")
    if "checkpoints" in files:
        lines.append(f"  {'checkpoints':13s} {files['checkpoints']}")
    return lines


def _final_network(trainer: Trainer) -> tuple[nn.Module | None, int | None]:
    """The network model.pt gets and the healthy update it comes from (None: the last one).

    A divergence stop has already restored the healthy networks; a run that ended over the
    bound (not yet stopped) gets its last healthy snapshot, the agent keeping its own; a
    network with non-finite parameters is never written (None).
    """
    network = trainer.agent.q_network
    for callback in trainer.callbacks:
        if not isinstance(callback, DivergenceGuard):
            continue
        if callback.restored_update is not None:
            return network, callback.restored_update
        snapshot = callback.healthy_at_end()
        if snapshot is not None:
            healthy = copy.deepcopy(network)
            healthy.load_state_dict(snapshot["q_network"])
            return healthy, int(snapshot["num_updates"])
    if not parameters_finite(network):
        return None, None
    return network, None
