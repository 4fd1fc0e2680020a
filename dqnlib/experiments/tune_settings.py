"""What a tuning study searches (``study.json``): the env, budget, search space, objective and
pruner, checked before any trial runs, and each trial's config."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

from dqnlib.config import ConfigError
from dqnlib.envs.make import EnvError, make_env
from dqnlib.experiments.space import Param, space_from_dict
from dqnlib.experiments.spec import ExperimentError
from dqnlib.presets import resolve_config

OBJECTIVES = ("area", "final")
PRUNERS = ("median", "halving", "none")


@dataclass(frozen=True)
class TuneSettings:
    """What a study searches: saved as ``study.json``; a resumed study must match it.

    Args:
        env_id: The environment id.
        steps: Env steps per trial run.
        space: The search space in file form (``space_from_dict``).
        preset: The base preset (a name or ``.json`` path); None: the env's default.
        seeds: The seeds each trial trains on (the mean score is the trial's value).
        overrides: ``key=value`` overrides every trial shares.
        objective: "area" or "final".
        pruner: "median", "halving" or "none".
        pruner_startup: Trials finished before any is pruned.
        pruner_warmup: The share of the budget run before pruning, in [0, 1).
        sampler_seed: The TPE sampler's seed.
        imports: Modules the trials import.
    """

    env_id: str
    steps: int
    space: dict[str, Any]
    preset: str | None = None
    seeds: tuple[int, ...] = (0,)
    overrides: tuple[str, ...] = ()
    objective: str = "area"
    """``area``: the mean level of the evaluation curve (normalised area under it, rewarding
    fast and steady learning); ``final``: the last evaluation's mean return."""
    pruner: str = "median"
    pruner_startup: int = 2
    """Trials finished before any is pruned."""
    pruner_warmup: float = 0.25
    """Share of the budget a trial runs before it can be pruned."""
    sampler_seed: int = 0
    imports: tuple[str, ...] = ()

    def validate(self) -> list[Param]:
        """Check every setting and that each space key is a config field; the parameters."""
        if self.objective not in OBJECTIVES:
            raise ExperimentError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.pruner not in PRUNERS:
            raise ExperimentError(f"pruner must be one of {PRUNERS}, got {self.pruner!r}")
        if self.steps < 1 or self.pruner_startup < 0 or not 0 <= self.pruner_warmup < 1:
            raise ExperimentError(
                "steps must be >= 1, pruner startup >= 0 and pruner warm-up in [0, 1), got "
                f"{self.steps}, {self.pruner_startup}, {self.pruner_warmup}"
            )
        if not self.seeds:
            raise ExperimentError("give at least one seed per trial")
        params = space_from_dict(self.space)
        config = self.config(0, {})
        try:
            make_env(self.env_id, info_mask=False, **config.env_kwargs).close()
        except EnvError as err:
            raise ExperimentError(str(err)) from None
        if config.eval.every_steps == 0 or config.eval.every_steps > self.steps:
            raise ExperimentError(
                f"tuning scores the evaluation curve, but eval.every_steps is "
                f"{config.eval.every_steps} for a budget of {self.steps}: set it below the budget"
            )
        for param in params:
            value = param.choices[0] if param.kind == "categorical" else param.low
            value = int(value) if param.kind == "int" else value
            try:
                self.config(0, {param.key: value})
            except ConfigError as err:
                raise ExperimentError(f"space {param.key}: {err}") from None
        return params

    def config(self, seed: int, params: dict[str, Any]) -> Any:
        """The config of one trial's run.

        Args:
            seed: The run's seed.
            params: Sampled values by dotted config key.

        Returns:
            The resolved config.

        Raises:
            ConfigError: If the preset or a value is invalid.
        """
        sampled = [f"{key}={json.dumps(value)}" for key, value in params.items()]
        return resolve_config(
            self.env_id,
            self.preset,
            seed=seed,
            steps=self.steps,
            overrides=[*self.overrides, *sampled],
        )

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON values (``study.json``)."""
        data = asdict(self)
        return json.loads(json.dumps(data))  # tuples as lists, as read back

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TuneSettings:
        """Settings from ``to_dict()``'s form.

        Args:
            data: What ``to_dict()`` returned.

        Returns:
            The settings.

        Raises:
            ExperimentError: If a key is unknown or missing.
        """
        data = dict(data)
        for key in ("seeds", "overrides", "imports"):
            data[key] = tuple(data.get(key, ()))
        try:
            return cls(**data)
        except TypeError as err:
            raise ExperimentError(f"study settings: {err}") from None
