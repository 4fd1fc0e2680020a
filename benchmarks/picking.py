"""Picking benchmark: greedy success per start mode against env steps, and the env's speed.

Trains Dueling DDQN with one memory partition per start mode (the preset
``dueling-ddqn-startmodes`` of ``dqnlib/Pick-v1``) on the vector observation, and every
``--eval-every`` env steps plays ``--eval-episodes`` greedy episodes from each start mode.

    python -m benchmarks.picking --steps 1000000 --seeds 0 1 2 --jobs 2  # the full protocol
    python -m benchmarks.picking --steps 200000 --seeds 0 --tag quick   # what fits a laptop
    python -m benchmarks.picking --speed                                # env steps/s only

Writes ``benchmarks/results/picking_<tag>.csv`` (one row per seed, step and start mode),
``picking_<tag>.png`` (success against env steps, mean and range over seeds),
``picking_<tag>.json`` (settings, machine, wall times) and, with ``--speed``,
``picking_speed.json``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dqnlib.builders import apply_cpu_settings, build_agent, build_collector, make_vec_env
from dqnlib.config import Config, config_from_dict, merge, parse_override
from dqnlib.envs import PICK_ID
from dqnlib.presets import preset_overrides
from dqnlib.training.callbacks import Callback, crossed
from dqnlib.training.trainer import Trainer

RESULTS = Path(__file__).resolve().parent / "results"
FIELDS = ("seed", "step", "start_mode", "success", "mean_return", "episodes", "train_seconds")


def _pick():
    from dqnlib.envs import pick  # imports MuJoCo

    return pick


@dataclass
class SuccessPerStartMode(Callback):
    """Greedy success rate of the agent from each start mode, every ``every`` env steps."""

    env_kwargs: dict[str, Any]
    every: int
    episodes: int
    seed: int
    export_path: Path | None = None
    """Where the network is written as TorchScript after every measurement (None: nowhere)."""
    csv_path: Path | None = None
    """CSV the rows are appended to as they are measured (None: kept in ``rows`` only)."""
    rows: list[dict[str, Any]] = field(default_factory=list)
    _last_step: int = 0

    def __post_init__(self) -> None:
        self.env = _pick().PickEnv(**self.env_kwargs)

    def on_step(self, trainer: Trainer) -> None:
        step = trainer.state.step
        if crossed(self._last_step, step, self.every):
            self.measure(trainer)
        self._last_step = step

    def on_training_end(self, trainer: Trainer) -> None:
        if not self.rows or self.rows[-1]["step"] != trainer.state.step:
            self.measure(trainer)

    def measure(self, trainer: Trainer) -> None:
        """Play the greedy episodes now and append one row per start mode."""
        start = time.perf_counter()
        for mode_index, mode in enumerate(_pick().START_MODES):
            wins, returns = 0, []
            for episode in range(self.episodes):
                seed = 1_000_000 + 10_000 * mode_index + episode  # same starts at every eval
                obs, _ = self.env.reset(seed=seed, options={"start_mode": mode})
                total, done, info = 0.0, False, {}
                while not done:
                    action = int(trainer.agent.predict(_batch_of_one(obs))[0])
                    obs, reward, terminated, truncated, info = self.env.step(action)
                    total += float(reward)
                    done = terminated or truncated
                wins += bool(info["is_success"])
                returns.append(total)
            self.rows.append(
                {
                    "seed": self.seed,
                    "step": trainer.state.step,
                    "start_mode": mode,
                    "success": wins / self.episodes,
                    "mean_return": float(np.mean(returns)),
                    "episodes": self.episodes,
                    "train_seconds": round(trainer.state.train_seconds, 1),
                }
            )
        if self.csv_path is not None:
            new = not self.csv_path.exists()
            with self.csv_path.open("a", newline="") as handle:
                writer = csv.DictWriter(handle, FIELDS)
                if new:
                    writer.writeheader()
                writer.writerows(self.rows[-3:])
        if self.export_path is not None:
            from dqnlib.export import export_torchscript

            example = _stack([self.env.reset(seed=s)[0] for s in range(8)])
            meta = {
                "env_id": PICK_ID,
                "step": trainer.state.step,
                "env_kwargs": str(self.env_kwargs),
            }
            export_torchscript(trainer.agent.q_network, example, self.export_path, metadata=meta)
        trainer.state.eval_seconds += time.perf_counter() - start
        line = ", ".join(f"{r['start_mode']} {r['success']:.0%}" for r in self.rows[-3:])
        print(f"seed {self.seed} step {trainer.state.step}: {line}", flush=True)


def _batch_of_one(obs):
    """A batch of one observation (a Dict observation entry by entry)."""
    return {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else obs[None]


def _stack(observations: list):
    """A batch of observations (a Dict observation entry by entry)."""
    if isinstance(observations[0], dict):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}
    return np.stack(observations)


def make_config(preset: str, steps: int, seed: int, overrides: list[str]) -> Config:
    """The preset's config for ``seed`` and ``steps``, with ``key=value`` overrides applied."""
    data: dict[str, Any] = merge(preset_overrides(PICK_ID, preset), {"env_id": PICK_ID})
    data = merge(data, {"seed": seed, "train": {"total_steps": steps}, "eval": {"every_steps": 0}})
    for text in overrides:
        data = merge(data, parse_override(text))
    return config_from_dict(data)


def train_seed(
    config: Config,
    env_kwargs: dict[str, Any],
    eval_every: int,
    eval_episodes: int,
    export_path: Path | None = None,
    csv_path: Path | None = None,
) -> tuple[list[dict[str, Any]], float]:
    """Train one seed; return the evaluation rows and the wall time (s)."""
    apply_cpu_settings(config)
    env = make_vec_env(PICK_ID, config.train.num_envs, **env_kwargs)
    agent = build_agent(
        config, env.single_observation_space, env.single_action_space, config.train.num_envs
    )
    evaluator = SuccessPerStartMode(
        env_kwargs, eval_every, eval_episodes, config.seed, export_path, csv_path
    )
    collector = build_collector(config, env, agent, agent.replay)
    trainer = Trainer(agent, collector, config.train, callbacks=[evaluator], progress=False)
    start = time.perf_counter()
    trainer.run()
    env.close()
    return evaluator.rows, time.perf_counter() - start


def describe(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """JSON-able ``PickEnv`` keyword arguments (a ``PickTask`` as its spec's fields)."""
    pick = _pick()
    return {
        k: dataclasses.asdict(v.spec) if isinstance(v, pick.PickTask) else v
        for k, v in env_kwargs.items()
    }


def _train_job(job: tuple) -> tuple[list[dict[str, Any]], float]:
    return train_seed(*job)


def env_kwargs_from(task: list[str]) -> dict[str, Any]:
    """``PickEnv``'s ``task`` argument for ``TaskSpec`` overrides such as ``reward_scale=0.01``."""
    if not task:
        return {}
    pick = _pick()
    spec = {k: v for text in task for k, v in parse_override(text).items()}
    return {"task": pick.PickTask(pick.TaskSpec(**spec))}


def plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Success rate per start mode against env steps: mean over seeds, shaded min..max."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for mode in dict.fromkeys(r["start_mode"] for r in rows):
        steps = sorted({r["step"] for r in rows if r["start_mode"] == mode})
        values = [[r["success"] for r in rows if r["start_mode"] == mode and r["step"] == s]
                  for s in steps]  # fmt: skip
        mean = [np.mean(v) for v in values]
        (line,) = ax.plot(steps, mean, marker="o", ms=3, label=mode)
        lo, hi = [min(v) for v in values], [max(v) for v in values]
        ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2)
    ax.axhline(0.9, color="grey", lw=0.8, ls="--")
    ax.axhline(0.5, color="grey", lw=0.8, ls=":")
    ax.set(xlabel="env steps", ylabel="greedy success rate", ylim=(-0.02, 1.02), title=title)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def measure_speed(steps: int) -> dict[str, float]:
    """Env steps per CPU second: vector observation, 84x84 images from each camera setup."""
    pick = _pick()
    from dqnlib.envs.pick.scripted_check import steps_per_second

    out = {"vector": steps_per_second(pick.PickEnv(), steps)}
    for cameras in (("wrist",), ("scene",), ("scene", "wrist")):  # the default first
        env = pick.PickEnv(observation="image", image=pick.ImageSpec(cameras=cameras))
        out["image_" + "+".join(cameras)] = steps_per_second(env, max(steps // 5, 1))
        env.close()
    return out


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps per seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--preset", default="dueling-ddqn-startmodes")
    parser.add_argument("--set", nargs="*", default=[], help="config overrides key=value")
    parser.add_argument("--task", nargs="*", default=[], help="TaskSpec overrides key=value")
    parser.add_argument("--episode-steps", type=int, default=200, help="PickEnv max_episode_steps")
    parser.add_argument(
        "--observation", default="vector", choices=("vector", "image", "image+proprio"),
        help="PickEnv observation: the vector, the wrist camera, or both as a Dict",
    )  # fmt: skip
    parser.add_argument("--eval-every", type=int, default=25_000, help="env steps")
    parser.add_argument("--eval-episodes", type=int, default=50, help="per start mode")
    parser.add_argument("--jobs", type=int, default=1, help="seeds trained in parallel")
    parser.add_argument("--tag", default="vector", help="name of the result files")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument(
        "--export-dir", type=Path, default=None, help="write each seed's network here (TorchScript)"
    )
    parser.add_argument("--speed", action="store_true", help="measure env steps/s and exit")
    parser.add_argument("--speed-steps", type=int, default=5000)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        from benchmarks.machine import machine_record
    except ImportError:  # run outside the repository root
        machine_record = dict
    if args.speed:
        torch.set_num_threads(1)
        speeds = measure_speed(args.speed_steps)
        for name, rate in speeds.items():
            print(f"{name:20s} {rate:7.0f} env steps/s (one core, random actions)")
        record = {"steps_per_second": speeds, "machine": machine_record()}
        (args.out / "picking_speed.json").write_text(json.dumps(record, indent=2))
        return

    env_kwargs = env_kwargs_from(args.task) | {"max_episode_steps": args.episode_steps}
    if args.observation != "vector":
        env_kwargs["observation"] = args.observation
    csv_path = args.out / f"picking_{args.tag}.csv"
    configs = {seed: make_config(args.preset, args.steps, seed, args.set) for seed in args.seeds}
    jobs = []
    for seed, config in configs.items():
        export = None
        if args.export_dir is not None:
            args.export_dir.mkdir(parents=True, exist_ok=True)
            export = args.export_dir / f"picking_{args.tag}_seed{seed}.pt"
        partial = args.out / f"picking_{args.tag}.seed{seed}.partial.csv"  # appended as measured
        partial.unlink(missing_ok=True)
        jobs.append((config, env_kwargs, args.eval_every, args.eval_episodes, export, partial))
    if args.jobs > 1:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(args.jobs, len(jobs)), mp_context=context) as pool:
            results = list(pool.map(_train_job, jobs))
    else:
        results = [_train_job(job) for job in jobs]
    all_rows = [row for rows, _ in results for row in rows]
    wall = {seed: seconds for seed, (_, seconds) in zip(configs, results, strict=True)}
    with csv_path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, FIELDS)
        writer.writeheader()
        writer.writerows(all_rows)
    for job in jobs:
        job[-1].unlink(missing_ok=True)
    for seed, seconds in wall.items():
        print(f"seed {seed}: {seconds:.0f} s wall", flush=True)
    plot(all_rows, args.out / f"picking_{args.tag}.png", f"{PICK_ID}, {args.preset}")
    record = {
        "argv": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "wall_seconds": wall,
        "config_first_seed": configs[args.seeds[0]].to_dict(),
        "env": describe(env_kwargs),
        "machine": machine_record(),
    }
    (args.out / f"picking_{args.tag}.json").write_text(json.dumps(record, indent=2, default=str))


if __name__ == "__main__":
    main()
