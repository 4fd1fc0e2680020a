"""Child process for `benchmarks.baseline_commit`: one dqnlib version, trials on request.

Run as a script (``python benchmarks/version_worker.py --root ROOT --threads 1``) with
``PYTHONPATH=ROOT``; it imports only the standard library, torch and the dqnlib found under
ROOT (a request that needs dqnlib fails if another one is imported), so two versions of the
package never meet in one process. Requests and replies are JSON lines: requests on stdin,
replies on the process's original stdout; anything the library prints goes to stderr. Each
reply is ``{"ok": true, ...}`` or ``{"ok": false, "error": "Type: message"}``.

Requests (``op``):
- ``hello``: where dqnlib was imported from (unless ``"dqnlib": false``), torch's version
  and threads.
- ``prepare_update``: build a trainer from ``preset`` + ``overrides`` and ``run()`` it once
  (its ``train.total_steps`` collect the replay fill; ``learning_starts`` past the end, so no
  update runs), keeping ``trainer.agent``. Untimed.
- ``update``: ``updates`` calls of ``agent.update()``, timed -> ``updates_per_s``.
- ``prepare_floor`` / ``floor``: `update_throughput`'s ``torch-floor-fused-adam-flush`` trial
  of ``updates`` steps (working tree only: it imports ``benchmarks.update_throughput``)
  -> ``updates_per_s``.
- ``train``: build a trainer from ``preset`` + ``overrides`` (untimed), time ``trainer.run()``
  -> ``env_steps_per_s`` and ``steps``.
- ``prepare_act``: an agent of ``preset`` + ``overrides`` for ``num_envs`` CartPole envs, as
  `benchmarks.acting` builds it (the config's CPU settings applied), and a batch of random
  observations. Untimed.
- ``act``: ``calls`` calls of ``agent.act``, timed -> ``calls_per_s``.
- ``reset``: drop the agent and the floor (between comparisons); ``quit``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

ENV_ID = "CartPole-v1"
RESOLVE_CONFIG = ("dqnlib", "dqnlib.presets", "dqnlib.config", "dqnlib.cli")
"""Modules tried in order for ``resolve_config`` (it lives in ``dqnlib.cli`` at 36f4641)."""


def resolve_config() -> Callable[..., Any]:
    """``resolve_config`` from the first module of `RESOLVE_CONFIG` that has it."""
    import importlib

    for name in RESOLVE_CONFIG:
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        if hasattr(module, "resolve_config"):
            return module.resolve_config
    raise ImportError(f"no resolve_config in any of {', '.join(RESOLVE_CONFIG)}")


def make_trainer(preset: str, overrides: Sequence[str]) -> Any:
    """``build_trainer`` on ``resolve_config(CartPole-v1, preset, overrides=...)``, no run_dir."""
    from dqnlib.build import build_trainer

    config = resolve_config()(ENV_ID, preset, overrides=list(overrides))
    return build_trainer(config, progress=False)


class Worker:
    """The state kept between requests: the agent being updated, the floor's step."""

    def __init__(self, root: Path) -> None:
        self.root = root.resolve()
        self.agent: Any = None
        self.obs: Any = None
        self.floor: Callable[[int], Any] | None = None

    def dqnlib_file(self) -> str:
        """Import dqnlib; `ImportError` unless it comes from under the worker's root."""
        import dqnlib

        found = Path(dqnlib.__file__).resolve()
        if self.root not in found.parents:
            raise ImportError(f"dqnlib imported from {found}, not from {self.root}")
        return str(found)

    def hello(self, request: dict[str, Any]) -> dict[str, Any]:
        import torch

        found = self.dqnlib_file() if request.get("dqnlib", True) else None
        return {"dqnlib_file": found, "torch": torch.__version__,
                "torch_threads": torch.get_num_threads()}  # fmt: skip

    def prepare_update(self, request: dict[str, Any]) -> dict[str, Any]:
        self.dqnlib_file()
        trainer = make_trainer(request["preset"], request["overrides"])
        trainer.run()
        self.agent = trainer.agent
        return {"filled_steps": _steps_done(trainer, -1)}

    def update(self, request: dict[str, Any]) -> dict[str, Any]:
        if self.agent is None:
            raise RuntimeError("update before prepare_update")
        agent, n = self.agent, int(request["updates"])
        start = time.perf_counter()
        for _ in range(n):
            agent.update()
        return {"updates_per_s": n / (time.perf_counter() - start)}

    def prepare_act(self, request: dict[str, Any]) -> dict[str, Any]:
        import gymnasium as gym
        import numpy as np
        from dqnlib.build import apply_cpu_settings, build_agent

        self.dqnlib_file()
        config = resolve_config()(ENV_ID, request["preset"], overrides=list(request["overrides"]))
        apply_cpu_settings(config)
        n = int(request["num_envs"])
        space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
        self.agent = build_agent(config, space, gym.spaces.Discrete(2), n)
        self.obs = np.random.default_rng(0).standard_normal((n, 4)).astype(np.float32)
        return {}

    def act(self, request: dict[str, Any]) -> dict[str, Any]:
        if self.agent is None:
            raise RuntimeError("act before prepare_act")
        agent, obs, n = self.agent, self.obs, int(request["calls"])
        start = time.perf_counter()
        for step in range(n):
            agent.act(obs, step)
        return {"calls_per_s": n / (time.perf_counter() - start)}

    def prepare_floor(self, request: dict[str, Any]) -> dict[str, Any]:
        from benchmarks.update_throughput import torch_floor

        # exactly update_throughput's `torch-floor-fused-adam-flush` trial, `updates` steps
        self.floor = torch_floor(int(request["updates"]), fused=True, flush=True)()
        return {}

    def floor_rate(self, _: dict[str, Any]) -> dict[str, Any]:
        if self.floor is None:
            raise RuntimeError("floor before prepare_floor")
        return dict(self.floor(0).metrics)

    def reset(self, _: dict[str, Any]) -> dict[str, Any]:
        import gc

        self.agent = self.floor = self.obs = None
        gc.collect()
        return {}

    def train(self, request: dict[str, Any]) -> dict[str, Any]:
        self.dqnlib_file()
        trainer = make_trainer(request["preset"], request["overrides"])
        start = time.perf_counter()
        trainer.run()
        seconds = time.perf_counter() - start
        steps = _steps_done(trainer, int(request["steps"]))
        return {"env_steps_per_s": steps / seconds, "steps": steps}


def _steps_done(trainer: Any, fallback: int) -> int:
    """``trainer.state.step`` where the trainer has one, else `fallback`."""
    state = getattr(trainer, "state", None)
    return int(getattr(state, "step", fallback))


def serve(worker: Worker, requests: TextIO, replies: TextIO) -> None:
    """Answer JSON-line requests until ``quit`` or end of input."""
    handlers: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
        "hello": worker.hello,
        "prepare_update": worker.prepare_update,
        "update": worker.update,
        "prepare_floor": worker.prepare_floor,
        "floor": worker.floor_rate,
        "train": worker.train,
        "prepare_act": worker.prepare_act,
        "act": worker.act,
        "reset": worker.reset,
    }
    for line in requests:
        request = json.loads(line)
        if request["op"] == "quit":
            break
        try:
            reply = {"ok": True, **handlers[request["op"]](request)}
        except Exception as exc:  # reported to the parent, which records the contender's error
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        replies.write(json.dumps(reply) + "\n")
        replies.flush()


def main(argv: Sequence[str] | None = None) -> int:
    """Set the threads, then serve requests (dqnlib is imported by those that need it)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--root", type=Path, required=True, help="the tree dqnlib must come from")
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    args = parser.parse_args(argv)
    replies = os.fdopen(os.dup(1), "w", encoding="utf-8")
    os.dup2(2, 1)  # library output goes to stderr, the protocol keeps the original stdout
    import torch

    torch.set_num_threads(args.threads)
    serve(Worker(args.root), sys.stdin, replies)
    return 0


if __name__ == "__main__":
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]
    raise SystemExit(main())
