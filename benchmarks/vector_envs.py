"""Collection throughput by vector backend: env steps/s of dqnlib's collector with the envs
in the training process (``train.vector="sync"``), one worker process each (``"async"``) or
EnvPool's C++ thread pool (``"envpool"``, skipped without the ``envpool`` extra).

The collector runs as in training (n-step 1, a replay as its sink, finished envs reset
after every step) with an agent that acts at random (epsilon 1: the network never runs), so
the figure is the env plus the collector, not the learner. Async workers are started before
timing (their start, a second or more each, is paid once per run).
"""

from __future__ import annotations

from typing import Any

from benchmarks.budgets import Budget
from benchmarks.harness import Comparison, Contender, Measurement, Trial, require


def _collector(env_id: str, num_envs: int, vector: str, env_kwargs: dict[str, Any]) -> Any:
    from dqnlib.builders import build_agent, build_collector
    from dqnlib.envs.make import make_vec_env
    from dqnlib.presets import resolve_config

    overrides = ["exploration.eps_start=1.0", "exploration.eps_end=1.0", "returns.n_step=1",
                 "replay.partitions=[]", "replay.capacity=20000"]  # fmt: skip
    config = resolve_config(env_id, None, overrides=overrides)
    env = make_vec_env(env_id, num_envs, vector=vector, **env_kwargs)
    agent = build_agent(config, env.single_observation_space, env.single_action_space, num_envs)
    collector = build_collector(config, env, agent, agent.replay)
    collector.start()
    return collector


def collect(env_id: str, num_envs: int, vector: str, steps: int, **env_kwargs: Any) -> Any:
    """A trial: ``steps`` env steps (summed over envs) through the collector; steps/s."""

    def setup() -> Trial:
        if env_id.startswith("dqnlib/"):
            require("mujoco")
        if env_id.startswith("ALE/"):
            require("ale_py")
            require("cv2")
        if vector == "envpool":
            require("envpool")
        collector = _collector(env_id, num_envs, vector, env_kwargs)

        def trial(_: int) -> Measurement:
            import time

            start, done = time.perf_counter(), 0
            while done < steps:
                outcome = collector.step()
                done += outcome.kept
                if outcome.done.any():
                    collector.reset_finished()
            return Measurement({"env_steps_per_s": done / (time.perf_counter() - start)})

        return trial

    return setup


def comparisons(budget: Budget) -> list[Comparison]:
    """Sync against async on CartPole-v1 (``budget.vector_envs`` envs) and the picking arm."""
    steps = budget.collect_steps
    units = {"env_steps_per_s": "env steps/s"}
    out = []
    for n in budget.vector_envs:
        out.append(
            Comparison(
                f"collect_cartpole_x{n}",
                f"Env steps/s of the collector, CartPole-v1 x {n} envs, random actions.",
                units,
                [
                    Contender(v, collect("CartPole-v1", n, v, steps))
                    for v in ("sync", "async", "envpool")
                ],
                reference="sync",
            )
        )
    if budget.atari_envs:
        n = budget.atari_envs
        out.append(
            Comparison(
                f"collect_pong_x{n}",
                f"Env steps/s of the collector, Pong x {n} envs, random actions: ale-py with "
                "dqnlib's wrappers (ALE/Pong-v5: 84x84 grayscale, 4 stacked frames, frame skip "
                "4) in sync and async vector envs, against EnvPool's C++ preprocessing "
                "(Pong-v5, the same pipeline in its threads).",
                units,
                [Contender("sync", collect("ALE/Pong-v5", n, "sync", steps // 10)),
                 Contender("async", collect("ALE/Pong-v5", n, "async", steps // 10)),
                 Contender("envpool", collect("Pong-v5", n, "envpool", steps // 10))],
                reference="sync",
            )
        )  # fmt: skip
    if budget.pick_envs:
        n = budget.pick_envs
        out.append(
            Comparison(
                f"collect_pick_x{n}",
                f"Env steps/s of the collector, the picking arm (dqnlib/Pick-v1, vector "
                f"observation) x {n} envs, random actions.",
                units,
                [
                    Contender(v, collect("dqnlib/Pick-v1", n, v, steps // 10))
                    for v in ("sync", "async")
                ],
                reference="sync",
            )
        )
    return out
