"""Experiments as a researcher runs them: many seeds in parallel (``run_experiment``),
comparisons with honest statistics (``compare``) and hyperparameter search (``tune``)."""

from dqnlib.experiments.runner import RunResult, load_experiment, run_experiment
from dqnlib.experiments.spec import (
    Condition,
    ExperimentError,
    ExperimentSpec,
    RunSpec,
    load_spec,
    single_condition,
    spec_from_dict,
)

__all__ = [
    "Condition",
    "ExperimentError",
    "ExperimentSpec",
    "RunResult",
    "RunSpec",
    "load_experiment",
    "load_spec",
    "run_experiment",
    "single_condition",
    "spec_from_dict",
]
