"""Search spaces for ``dqnlib tune``: config keys and the ranges Optuna samples them from.

A space file (JSON, or TOML on Python 3.11+) maps dotted config keys to ranges::

    {"agent.lr": {"type": "float", "low": 1e-4, "high": 3e-3, "log": true},
     "train.batch_size": {"type": "categorical", "choices": [32, 64, 128]},
     "network.hidden_sizes": {"type": "categorical", "choices": [[64, 64], [256, 256]]},
     "agent.target_update_period": {"type": "int", "low": 100, "high": 2000, "log": true}}

Every key must be a field ``--set`` accepts; the values sampled are passed as ``--set`` would.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dqnlib.config.base import read_json_object
from dqnlib.experiments.spec import ExperimentError

if TYPE_CHECKING:
    import optuna

_PRIMITIVE = (type(None), bool, int, float, str)


@dataclass(frozen=True)
class Param:
    """One dimension of a search space.

    Args:
        key: The dotted config key.
        kind: "float", "int" or "categorical".
        low: The lower bound (float and int).
        high: The upper bound (float and int).
        log: Whether to sample on a log scale (float and int).
        choices: The values of a categorical.
    """

    key: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def suggest(self, trial: optuna.Trial) -> Any:
        """Sample this dimension for ``trial`` (Optuna's ``suggest_*``).

        Args:
            trial: The Optuna trial.

        Returns:
            The sampled value, in the config's form.
        """
        if self.kind == "float":
            return trial.suggest_float(self.key, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        if all(isinstance(c, _PRIMITIVE) for c in self.choices):
            return trial.suggest_categorical(self.key, list(self.choices))
        # Optuna stores only plain values: lists (layer sizes) travel as JSON text
        text = trial.suggest_categorical(self.key, [json.dumps(c) for c in self.choices])
        return json.loads(text)

    def decode(self, stored: Any) -> Any:
        """A value as Optuna stored it (``trial.params``) back to the config's form.

        Args:
            stored: The value in ``trial.params``.

        Returns:
            The value in the config's form (lists back from their JSON text).
        """
        if self.kind == "categorical" and not all(isinstance(c, _PRIMITIVE) for c in self.choices):
            return json.loads(stored)
        return stored


def default_space(steps: int) -> dict[str, dict[str, Any]]:
    """Ranges for the parts every DQN run has, for a budget of ``steps`` env steps.

    Args:
        steps: The env steps per trial (scales ``exploration.eps_steps``' range).

    Returns:
        The space in file form.
    """
    return {
        "agent.lr": {"type": "float", "low": 1e-4, "high": 3e-3, "log": True},
        "returns.gamma": {"type": "categorical", "choices": [0.98, 0.99, 0.995]},
        "agent.target_update_period": {
            "type": "categorical",
            "choices": [100, 250, 500, 1000, 2000],
        },
        "train.batch_size": {"type": "categorical", "choices": [32, 64, 128, 256]},
        "returns.n_step": {"type": "categorical", "choices": [1, 3, 5]},
        "network.hidden_sizes": {
            "type": "categorical",
            "choices": [[64, 64], [128, 128], [256, 256]],
        },
        "exploration.eps_end": {"type": "float", "low": 0.01, "high": 0.1, "log": True},
        "exploration.eps_steps": {
            "type": "int",
            "low": max(1, steps // 50),
            "high": max(2, steps // 2),
            "log": True,
        },
        "train.train_every": {"type": "categorical", "choices": [1, 2, 4]},
    }


def _param(key: str, spec: Any) -> Param:
    if not isinstance(spec, dict):
        raise ExperimentError(f"space {key}: give a table with a type, got {spec!r}")
    kind = spec.get("type")
    allowed = {
        "float": {"type", "low", "high", "log"},
        "int": {"type", "low", "high", "log"},
        "categorical": {"type", "choices"},
    }
    if kind not in allowed:
        raise ExperimentError(f"space {key}: type must be float, int or categorical, got {kind!r}")
    unknown = sorted(set(spec) - allowed[kind])
    if unknown:
        raise ExperimentError(f"space {key}: unknown fields {unknown} for type {kind}")
    if kind == "categorical":
        choices = spec.get("choices")
        if not isinstance(choices, list) or not choices:
            raise ExperimentError(f"space {key}: choices must be a non-empty list")
        return Param(key, kind, choices=tuple(choices))
    low, high, log = spec.get("low"), spec.get("high"), spec.get("log", False)
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high))
    if not numbers or not low < high or (log and low <= 0) or not isinstance(log, bool):
        raise ExperimentError(
            f"space {key}: needs numbers low < high (low > 0 with log), got low={low!r}, "
            f"high={high!r}, log={log!r}"
        )
    if kind == "int" and not (float(low).is_integer() and float(high).is_integer()):
        raise ExperimentError(f"space {key}: int bounds must be whole numbers")
    return Param(key, kind, float(low), float(high), log)


def space_from_dict(data: dict[str, Any]) -> list[Param]:
    """The parameters of a space in file form.

    Args:
        data: Dotted config key -> range (``type`` float, int or categorical, and its fields).

    Returns:
        One ``Param`` per key.

    Raises:
        ExperimentError: If the space is empty or a range is malformed.
    """
    if not data:
        raise ExperimentError("the search space is empty")
    return [_param(key, spec) for key, spec in data.items()]


def read_space(path: str | Path) -> dict[str, Any]:
    """A space file's contents (``.json``, or ``.toml`` on Python 3.11+).

    Args:
        path: The space file.

    Returns:
        Its contents (check them with ``space_from_dict``).

    Raises:
        ExperimentError: If a TOML file is unreadable or needs Python 3.11.
        ConfigError: If a JSON file is unreadable or not an object.
    """
    path = Path(path)
    if path.suffix == ".toml":
        try:
            import tomllib
        except ModuleNotFoundError:
            raise ExperimentError(f"{path}: TOML needs Python 3.11+; write it as JSON") from None
        try:
            return tomllib.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise ExperimentError(f"space file {path} is unreadable: {err}") from None
    return read_json_object(path, "space file")
