"""Experiment files: conditions x seeds x envs, read from TOML or JSON (never run as code).

An experiment file names the runs of one study::

    name = "partitioned-memory"
    envs = ["CartPole-v1"]          # or: env = "CartPole-v1"
    seeds = 5                       # seeds 0..4, or a list: [0, 3, 7]
    steps = 30000                   # env steps per run (default: each preset's own)
    set = ["eval.every_steps=1000"] # overrides every condition shares
    imports = []                    # modules to register envs, each also given with --import

    [[conditions]]
    name = "uniform"
    preset = "ddqn"

    [[conditions]]
    name = "partitioned"
    preset = "ddqn"
    set = ["replay.partitions=[{\\"name\\": \\"failure\\", \\"share\\": 0.1}]"]

Each (env, condition, seed) is one run, trained as ``dqnlib train ENV --preset P --seed S
--steps N --set ...`` would train it.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from dqnlib.config import MAX_SEED, Config, ConfigError
from dqnlib.config.base import read_json_object
from dqnlib.envs.make import EnvError, make_env
from dqnlib.presets import resolve_config

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
_TOP_KEYS = {"name", "env", "envs", "seeds", "steps", "set", "imports", "conditions"}
_CONDITION_KEYS = {"name", "preset", "set"}


class ExperimentError(ConfigError):
    """An experiment file or directory is not usable; the message names the problem."""


@dataclass(frozen=True)
class Condition:
    """One variant of a study: a preset plus ``key=value`` overrides.

    Args:
        name: The condition's name (a directory name: 1-64 letters, digits, '.', '_' or '-').
        preset: A preset name or an absolute ``.json`` preset path; None: the env's default preset.
        overrides: ``key=value`` overrides of this condition.
    """

    name: str
    preset: str | None = None
    overrides: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment: what ``dqnlib train`` is asked to do.

    Args:
        env_id: The environment id.
        condition: The run's condition.
        seed: The run's seed.
        steps: ``train.total_steps``; None: the preset's.
        overrides: The experiment's shared overrides, then the condition's.
        imports: Modules the run imports (``--import``).
    """

    env_id: str
    condition: Condition
    seed: int
    steps: int | None
    overrides: tuple[str, ...]
    """The experiment's shared overrides, then the condition's."""
    imports: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """``ENV/CONDITION/seed-S``, the run's path under the experiment's ``runs/``."""
        return f"{self.env_id.replace('/', '_')}/{self.condition.name}/seed-{self.seed}"

    def config(self) -> Config:
        """The resolved config (defaults < preset < seed and steps < overrides)."""
        return resolve_config(
            self.env_id,
            self.condition.preset,
            seed=self.seed,
            steps=self.steps,
            overrides=self.overrides,
        )

    def train_args(self) -> list[str]:
        """The ``dqnlib train`` arguments (without ``--run-dir``) that start this run."""
        args = [self.env_id, "--seed", str(self.seed), "--no-progress"]
        if self.condition.preset is not None:
            args += ["--preset", self.condition.preset]
        if self.steps is not None:
            args += ["--steps", str(self.steps)]
        for text in self.overrides:
            args += ["--set", text]
        for module in self.imports:
            args += ["--import", module]
        return args

    def identity(self) -> dict[str, Any]:
        """What the run was asked to be (kept in its ``run.json``)."""
        condition = {**asdict(self.condition), "overrides": list(self.condition.overrides)}
        return {
            "env_id": self.env_id,
            "condition": condition,
            "seed": self.seed,
            "steps": self.steps,
            "overrides": list(self.overrides),
        }


@dataclass(frozen=True)
class ExperimentSpec:
    """A study: every condition over every seed on every env.

    Args:
        name: The experiment's name (a directory name).
        envs: The environment ids.
        conditions: The conditions, distinctly named.
        seeds: The seeds, distinct.
        steps: Env steps per run; None: each preset's own.
        overrides: ``key=value`` overrides every condition shares (before the condition's).
        imports: Modules every run imports.
    """

    name: str
    envs: tuple[str, ...]
    conditions: tuple[Condition, ...]
    seeds: tuple[int, ...]
    steps: int | None = None
    overrides: tuple[str, ...] = ()
    imports: tuple[str, ...] = field(default=())

    def runs(self) -> list[RunSpec]:
        """Every run, seed-major (the first seed of every condition comes first)."""
        return [
            RunSpec(
                env,
                condition,
                seed,
                self.steps,
                (*self.overrides, *condition.overrides),
                self.imports,
            )
            for seed in self.seeds
            for env in self.envs
            for condition in self.conditions
        ]

    def to_dict(self) -> dict[str, Any]:
        """The file form (JSON), which ``spec_from_dict`` reads back."""
        return {
            "name": self.name,
            "envs": list(self.envs),
            "seeds": list(self.seeds),
            "steps": self.steps,
            "set": list(self.overrides),
            "imports": list(self.imports),
            "conditions": [
                {"name": c.name, "preset": c.preset, "set": list(c.overrides)}
                for c in self.conditions
            ],
        }

    def validate(self) -> None:
        """Resolve every (env, condition) once and make each env once, so that a bad
        override or env id fails before any run starts."""
        made: set[str] = set()
        for run in self.runs()[: len(self.envs) * len(self.conditions)]:
            where = f"experiment {self.name!r}, condition {run.condition.name!r} on {run.env_id}"
            try:
                config = run.config()
                if run.env_id not in made:
                    make_env(run.env_id, info_mask=False, **config.env_kwargs).close()
                    made.add(run.env_id)
            except (ConfigError, EnvError) as err:
                raise ExperimentError(f"{where}: {err}") from None


def _strings(value: Any, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ExperimentError(f"{what} must be a list of strings, got {value!r}")
    return tuple(value)


def _name(value: Any, what: str) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise ExperimentError(
            f"{what} must be 1-64 letters, digits, '.', '_' or '-' (a directory name), "
            f"got {value!r}"
        )
    return value


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ExperimentError(f"seeds must be >= 1 (a count) or a list, got {value}")
        value = list(range(value))
    ok = isinstance(value, list) and value and all(type(s) is int for s in value)
    if not ok or not all(0 <= s <= MAX_SEED for s in value) or len(set(value)) != len(value):
        raise ExperimentError(
            f"seeds must be a count or a non-empty list of distinct ints in [0, {MAX_SEED}], "
            f"got {value!r}"
        )
    return tuple(value)


def _preset(value: Any, index: int, base: Path | None) -> str | None:
    """A preset name, or a ``.json`` file made absolute (relative to ``base``: the file's
    directory), so that the runs find it from any working directory."""
    if value is not None and not isinstance(value, str):
        raise ExperimentError(f"conditions[{index}].preset must be a string, got {value!r}")
    if value is None or not value.endswith(".json"):
        return value
    path = Path(value).expanduser()
    path = path if path.is_absolute() or base is None else base / path
    if not path.is_file():
        raise ExperimentError(f"conditions[{index}].preset: no preset file {path}")
    return str(path.resolve())


def _condition(data: Any, index: int, base: Path | None) -> Condition:
    if not isinstance(data, dict):
        raise ExperimentError(f"conditions[{index}] must be a table, got {data!r}")
    unknown = sorted(set(data) - _CONDITION_KEYS)
    if unknown:
        raise ExperimentError(
            f"conditions[{index}] has unknown keys {unknown}; allowed: {sorted(_CONDITION_KEYS)}"
        )
    preset = _preset(data.get("preset"), index, base)
    return Condition(
        _name(data.get("name"), f"conditions[{index}].name"),
        preset,
        _strings(data.get("set", []), f"conditions[{index}].set"),
    )


def spec_from_dict(
    data: dict[str, Any], *, source: str = "experiment", base: Path | None = None
) -> ExperimentSpec:
    """An ``ExperimentSpec`` from the file form; ``ExperimentError`` names what is wrong.
    Preset files are found relative to ``base`` (default: the working directory).

    Args:
        data: The file's contents (keys name, env or envs, seeds, steps, set, imports, conditions).
        source: The file, for error messages.
        base: The directory relative ``.json`` presets are found from; None: the working directory.

    Returns:
        The spec.

    Raises:
        ExperimentError: If a key is unknown or a value is invalid.
    """
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ExperimentError(f"{source} has unknown keys {unknown}; allowed: {sorted(_TOP_KEYS)}")
    if ("env" in data) == ("envs" in data):
        raise ExperimentError(f"{source} must give one of env (an id) or envs (a list of ids)")
    envs = (data["env"],) if "env" in data else data["envs"]
    envs = _strings(list(envs) if isinstance(envs, (list, tuple)) else envs, "envs")
    if not envs or len(set(envs)) != len(envs) or not all(envs):
        raise ExperimentError(f"envs must be distinct, non-empty ids, got {list(envs)}")
    steps = data.get("steps")
    if steps is not None and (type(steps) is not int or steps < 1):
        raise ExperimentError(f"steps must be an int >= 1 (or absent), got {steps!r}")
    raw_conditions = data.get("conditions", [{"name": "default"}])
    if not isinstance(raw_conditions, list) or not raw_conditions:
        raise ExperimentError("conditions must be a non-empty list of tables")
    conditions = tuple(_condition(c, i, base) for i, c in enumerate(raw_conditions))
    names = [c.name for c in conditions]
    if len(set(names)) != len(names):
        raise ExperimentError(f"condition names must be distinct, got {names}")
    return ExperimentSpec(
        name=_name(data.get("name"), "name"),
        envs=envs,
        conditions=conditions,
        seeds=_seeds(data.get("seeds", 1)),
        steps=steps,
        overrides=_strings(data.get("set", []), "set"),
        imports=_strings(data.get("imports", []), "imports"),
    )


def load_spec(path: str | Path) -> ExperimentSpec:
    """Read an experiment file: ``.toml`` (Python 3.11+) or ``.json``.

    Args:
        path: The file.

    Returns:
        The spec (presets relative to the file's directory).

    Raises:
        ExperimentError: If the file is unreadable, of another kind, or invalid.
    """
    path = Path(path)
    if path.suffix == ".toml":
        try:
            import tomllib
        except ModuleNotFoundError:  # Python 3.10
            raise ExperimentError(f"{path}: TOML needs Python 3.11+; write it as JSON") from None
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise ExperimentError(f"experiment file {path} is unreadable: {err}") from None
    elif path.suffix == ".json":
        data = read_json_object(path, "experiment file")
    else:
        raise ExperimentError(f"experiment file {path} must end in .toml or .json")
    return spec_from_dict(data, source=str(path), base=path.parent)


def single_condition(
    env_id: str,
    preset: str | None,
    seeds: Sequence[int],
    *,
    steps: int | None = None,
    overrides: Sequence[str] = (),
    imports: Sequence[str] = (),
    name: str | None = None,
) -> ExperimentSpec:
    """The experiment of ``dqnlib seeds``: one preset on one env over ``seeds``.

    Args:
        env_id: The environment id.
        preset: A preset name or ``.json`` path; None: the env's default.
        seeds: The seeds.
        steps: Env steps per run; None: the preset's.
        overrides: ``key=value`` overrides.
        imports: Modules the runs import.
        name: The experiment's name; None: ``ENV-PRESET``.

    Returns:
        The spec, with one condition named after the preset.

    Raises:
        ExperimentError: If a value is invalid.
    """
    label = Path(preset).stem if preset and preset.endswith(".json") else preset or "default"
    label = re.sub(r"[^A-Za-z0-9._-]", "_", label)[:64]
    spec = {
        "name": name or f"{env_id.replace('/', '_')}-{label}"[:64],
        "env": env_id,
        "seeds": list(seeds),
        "steps": steps,
        "set": list(overrides),
        "imports": list(imports),
        "conditions": [{"name": label, "preset": preset}],
    }
    return spec_from_dict(spec, source="dqnlib seeds")


def dumps(spec: ExperimentSpec) -> str:
    """The spec as indented JSON.

    Args:
        spec: The spec.

    Returns:
        The JSON text (with a trailing newline).
    """
    return json.dumps(spec.to_dict(), indent=2) + "\n"
