"""Import paths of dqnlib 0.2 that moved in 0.3: each still imports, with a DeprecationWarning.

``import dqnlib.loop`` gives the module ``dqnlib.training.trainer`` itself (one module object
under both names, so classes compare equal); ``from dqnlib.update_rule import TDRule`` gives
the name from where it lives now. Modules are found by name through ``importlib``, so this
compatibility layer adds no import arrows to the package.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType
from typing import Any

MODULES = {
    "dqnlib.agent": "dqnlib.agents.dqn_agent",
    "dqnlib.build": "dqnlib.builders",
    "dqnlib.build_replay": "dqnlib.builders.replay",
    "dqnlib.callbacks": "dqnlib.training.callbacks",
    "dqnlib.checkpoint": "dqnlib.run.checkpoint",
    "dqnlib.cli_experiments": "dqnlib.cli.experiments",
    "dqnlib.config_parse": "dqnlib.config.parse",
    "dqnlib.distributed.settings": "dqnlib.config.running",
    "dqnlib.distributed.trainer": "dqnlib.distributed.source",
    "dqnlib.distributions": "dqnlib.math.distributions",
    "dqnlib.divergence": "dqnlib.training.divergence",
    "dqnlib.envs.pick.evaluate": "dqnlib.envs.pick.scripted_check",
    "dqnlib.envs.pick.shipped": "dqnlib.policies.shipped",
    "dqnlib.faults": "dqnlib.run.faults",
    "dqnlib.loop": "dqnlib.training.trainer",
    "dqnlib.losses": "dqnlib.math.losses",
    "dqnlib.munchausen": "dqnlib.math.munchausen",
    "dqnlib.part_names": "dqnlib.builders.named",
    "dqnlib.parts": "dqnlib.registry.builtins",
    "dqnlib.plotting": "dqnlib.visual.plots",
    "dqnlib.returns": "dqnlib.math.returns",
    "dqnlib.rollout": "dqnlib.training.rollout",
    "dqnlib.run_dir": "dqnlib.run.resume",
    "dqnlib.run_files": "dqnlib.run.files",
    "dqnlib.run_lock": "dqnlib.run.lock",
    "dqnlib.run_log": "dqnlib.run.log",
    "dqnlib.serialization": "dqnlib.run.serialization",
    "dqnlib.settings": "dqnlib.config.base",
    "dqnlib.targets": "dqnlib.math.targets",
    "dqnlib.user_modules": "dqnlib.registry.imports",
    "dqnlib.video": "dqnlib.visual.video",
}
"""Old module name -> where its code lives now."""

NAMES: dict[str, dict[str, str]] = {
    "dqnlib.builders": {
        "build_trainer": "dqnlib.launch",
        "build_learner": "dqnlib.builders.parts:build_schedule",
    },
    "dqnlib.training.trainer": {
        "Learner": "dqnlib.training.updates:UpdateSchedule",
        "ReplayLearner": "dqnlib.training.updates:ReplaySchedule",
    },
    "dqnlib.training.rollout": {"RolloutLearner": "dqnlib.training.rollout:RolloutSchedule"},
    "dqnlib.distributed": {"DistributedTrainer": "dqnlib.training.trainer:Trainer"},
    "dqnlib.distributed.source": {"DistributedTrainer": "dqnlib.training.trainer:Trainer"},
    "dqnlib.envs.pick.bridge": {"SimulatedRobot": "dqnlib.envs.pick.sim_robot"},
    "dqnlib.distributed.ray_run": {
        "StartError": "dqnlib.distributed.ray_processes",
        "START_TIMEOUT_S": "dqnlib.distributed.ray_processes",
    },
    "dqnlib.update_rule": {
        "TDRule": "dqnlib.rules.td",
        "masked": "dqnlib.math.actions",
        "taken": "dqnlib.math.actions",
        "td_stats": "dqnlib.rules._common",
    },
}
"""Old module -> {name: new module, or ``module:new_name``} for names that left (or were
renamed in) a module that is still there; the module's ``__getattr__`` asks ``moved_name``."""


def _warn(old: str, new: str) -> None:
    warnings.warn(
        f"{old} moved to {new} in dqnlib 0.3; import it from there",
        DeprecationWarning,
        stacklevel=3,
    )


class _Alias(importlib.abc.Loader):
    """Loads an old name as the module that now holds its code."""

    def __init__(self, target: str) -> None:
        self.target = target
        self._spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(self.target)
        self._spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run (``create_module`` imported the target whole); the import system
        set the alias' spec on the module, so its own goes back."""
        module.__spec__ = self._spec


class _MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old module names of ``MODULES``."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        new = MODULES.get(fullname)
        if new is None:
            return None
        _warn(fullname, new)
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def moved_name(module: str, name: str) -> Any:
    """``name`` for a module's ``__getattr__``: from where it lives now, with a warning.

    Args:
        module: The old module's ``__name__``.
        name: The attribute asked for.

    Raises:
        AttributeError: If ``name`` never lived in ``module``.
    """
    new = NAMES.get(module, {}).get(name)
    if new is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    where, _, attr = new.partition(":")
    _warn(f"{module}.{name}", f"{where}.{attr or name}")
    return getattr(importlib.import_module(where), attr or name)


def install() -> None:
    """Put the finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
