"""What a tuning study leaves: the best trial as a preset file, ``trials.csv``, the
parameter importances as a PNG, and a line per trial."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dqnlib.config import merge, parse_override
from dqnlib.experiments.space import space_from_dict
from dqnlib.presets import default_preset, preset_file, preset_overrides
from dqnlib.run.checkpoint import atomic_write

if TYPE_CHECKING:
    from collections.abc import Callable

    import optuna

    from dqnlib.experiments.tune_settings import TuneSettings


def describe(trial: optuna.trial.FrozenTrial) -> str:
    """One line about a finished trial: its state, and its value or where it was pruned.

    Args:
        trial: The trial.

    Returns:
        The line.
    """
    state = trial.state.name.lower()
    steps = trial.intermediate_values
    if trial.state.name == "PRUNED" and steps:
        last = max(steps)
        return f"trial {trial.number}: pruned at env step {last} (evaluation {steps[last]:.2f})"
    value = "" if trial.value is None else f", value {trial.value:.2f}"
    return f"trial {trial.number}: {state}{value}"


def best_preset(study: optuna.Study, settings: TuneSettings) -> dict[str, Any]:
    """The best trial as a preset file: the base preset, the shared overrides, the sampled
    values and the budget, with a ``_source`` note saying where it came from.

    Args:
        study: The study (with a complete trial).
        settings: The study's settings.

    Returns:
        The preset, as a partial config dict.
    """
    best = study.best_trial
    params = {p.key: p for p in space_from_dict(settings.space)}
    if settings.preset is not None and settings.preset.endswith(".json"):
        data = preset_file(settings.preset)
    else:
        name = settings.preset or default_preset(settings.env_id)
        data = preset_overrides(settings.env_id, name) if name else {}
    sampled = [f"{k}={json.dumps(params[k].decode(v))}" for k, v in best.params.items()]
    for text in (*settings.overrides, *sampled):
        data = merge(data, parse_override(text))
    data = merge(data, {"train": {"total_steps": settings.steps}})
    source = {
        "tuned_by": "dqnlib tune",
        "env_id": settings.env_id,
        "base_preset": settings.preset,
        "trial": best.number,
        "value": best.value,
        "objective": settings.objective,
        "seeds": list(settings.seeds),
        "trials_in_study": len(study.trials),
        "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    return {"_source": source, **data}


def report(
    study: optuna.Study, settings: TuneSettings, study_dir: Path, echo: Callable[[str], None]
) -> tuple[Path | None, list[Path]]:
    """Write ``trials.csv``, ``best_preset.json`` and ``importance.png`` (when there are
    complete trials) and print the five best; (the preset's path or None, the files).

    Args:
        study: The study.
        settings: The study's settings.
        study_dir: Where the files go.
        echo: Where the lines go.
    """
    from optuna.trial import TrialState

    files = [study_dir / "trials.csv"]
    frame = study.trials_dataframe()
    frame.to_csv(files[0], index=False)
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    counts = {s: sum(t.state == s for t in study.trials) for s in TrialState}
    echo(
        f"{counts[TrialState.COMPLETE]} complete, {counts[TrialState.PRUNED]} pruned, "
        f"{counts[TrialState.FAIL]} failed trials"
    )
    if not complete:
        return None, files
    params = {p.key: p for p in space_from_dict(settings.space)}
    for trial in sorted(complete, key=lambda t: -(t.value or 0))[:5]:
        shown = ", ".join(f"{k}={_short(params[k].decode(v))}" for k, v in trial.params.items())
        echo(f"  {describe(trial)}: {shown}")
    path = study_dir / "best_preset.json"
    atomic_write(path, (json.dumps(best_preset(study, settings), indent=2) + "\n").encode())
    files.append(path)
    if len(complete) >= 2:
        files.append(plot_importance(study, study_dir / "importance.png"))
    else:
        echo("  no importance plot: it needs 2 complete trials")
    echo(
        f"best: trial {study.best_trial.number} ({study.best_value:.2f}) -> {path}\n"
        f"  train it: dqnlib train {settings.env_id} --preset {path}"
    )
    return path, files


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else json.dumps(value)


def plot_importance(study: optuna.Study, out: Path) -> Path:
    """Optuna's parameter importances (PED-ANOVA) as a bar chart.

    Args:
        study: The study (at least 2 complete trials).
        out: The PNG to write.

    Returns:
        ``out``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    importances = optuna.importance.get_param_importances(study)
    fig, ax = plt.subplots(figsize=(7, 0.4 * len(importances) + 1.2))
    names = list(importances)[::-1]
    ax.barh(names, [importances[n] for n in names], color="C0")
    ax.set_xlabel("importance (Optuna, PED-ANOVA; sums to 1)")
    ax.set_title(f"{len(study.trials)} trials")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
