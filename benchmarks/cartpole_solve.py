"""CartPole-v1 time to solve for dqnlib presets (the agent issue's benchmark).

    python -m benchmarks.cartpole_solve [--presets ddqn dqn ...] [--seeds 5] [--first-seed 0]
                                        [--steps 50000] [--stop-at-solve]
                                        [--set KEY=VALUE ...]

For each preset and seed: train with the preset's own config (its early stopping included),
evaluate greedily with the shared protocol (`solve_protocol`: 10 episodes every 1,000 env steps,
the same reset seeds as the peers), and report env steps and training seconds until the first
mean return >= 475, plus stability. Training seconds come from the loop's own clock, which
leaves out callback time (evaluations). `--stop-at-solve` ends each run at its first solve
(no stability figure, a fraction of the time: for choosing presets on held-out seeds);
`--set` overrides a config field of every preset run (as `dqnlib train --set`).
Results: benchmarks/results/cartpole_solve*.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path

from benchmarks.budgets import SUITES, Budget
from benchmarks.harness import Comparison, Contender, Measurement, Trial, require, run_comparison
from benchmarks.solve_protocol import ENV_ID, UNITS, EvalRecorder, solve_metrics

BEST_PRESET = "dueling-ddqn-scaled"
"""The preset the cross-library comparison is judged on, chosen on the held-out seeds 10-29
before it ran on the comparison's seeds 0-4: `dueling-ddqn-fast` with its inputs scaled by
the observation bounds (`network.input_scale="bounds"`), median 1,000 steps to the first
greedy evaluation >= 475 there, against 5,000 for `dueling-ddqn-fast`
(results/cartpole_solve_seeds10-29.md, run with --stop-at-solve; the other changes tried are
in docs/benchmarks.md)."""
DEFAULT_PRESET = "dueling-ddqn"
"""CartPole's default preset (the thesis experiments'), beside it in the comparison."""


def dqnlib_solve(
    preset: str,
    budget: Budget,
    first_seed: int = 0,
    stop_at_solve: bool = False,
    overrides: Sequence[str] = (),
) -> Callable[[], Trial]:
    """A contender that trains `preset` (with `overrides`, "key=value" texts) through dqnlib's
    trainer with an evaluation callback; round r uses seed first_seed + r. `stop_at_solve`
    ends a run at its first evaluation >= the threshold (its stability is then nan: no later
    evaluations)."""

    def setup() -> Trial:
        require("dqnlib.builders")
        from dqnlib import build_trainer
        from dqnlib.config import config_from_dict, merge, parse_override
        from dqnlib.presets import preset_overrides
        from dqnlib.training.callbacks import Callback

        base = preset_overrides(ENV_ID, preset)
        for text in overrides:
            base = merge(base, parse_override(text))

        class Evaluate(Callback):
            def __init__(self, recorder: EvalRecorder) -> None:
                self.recorder = recorder

            def on_step(self, trainer) -> None:
                self.recorder.maybe_evaluate(trainer.state.step)
                curve = self.recorder.curve
                if stop_at_solve and curve and curve[-1]["eval_return"] >= budget.solve_threshold:
                    trainer.state.stop = True

        def trial(round_index: int) -> Measurement:
            run = {
                "env_id": ENV_ID,
                "seed": first_seed + round_index,
                "train": {"total_steps": budget.solve_steps},
            }
            config = config_from_dict(merge(base, run))
            holder: list = []
            recorder = EvalRecorder(
                lambda obs: holder[0].agent.predict(obs),
                budget.eval_every,
                budget.eval_episodes,
                train_seconds=lambda: holder[0].state.train_seconds,
            )
            trainer = build_trainer(config, callbacks=[Evaluate(recorder)], progress=False)
            holder.append(trainer)
            trainer.run()
            recorder.finish(trainer.state.step)
            metrics = solve_metrics(recorder.curve, budget.solve_threshold)
            return Measurement(metrics, recorder.curve)

        return trial

    return setup


def preset_comparison(
    presets: Sequence[str],
    budget: Budget,
    first_seed: int = 0,
    stop_at_solve: bool = False,
    overrides: Sequence[str] = (),
) -> Comparison:
    """dqnlib presets side by side (each with `overrides`); one round per seed (first_seed,
    first_seed + 1, ...)."""
    suffix = "".join(f" {text}" for text in overrides)
    return Comparison(
        "cartpole_solve_presets",
        f"dqnlib presets on {ENV_ID}: env steps and training seconds until the greedy eval "
        f"({budget.eval_episodes} episodes every {budget.eval_every} steps) first reaches "
        f"{budget.solve_threshold:g}; budget {budget.solve_steps} steps; one round per seed, "
        f"from seed {first_seed}"
        + ("; each run stops at its first solve." if stop_at_solve else "."),
        UNITS,
        [
            Contender(
                f"dqnlib:{p}{suffix}", dqnlib_solve(p, budget, first_seed, stop_at_solve, overrides)
            )
            for p in presets
        ],
        reference=f"dqnlib:{presets[0]}{suffix}",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the presets for several seeds and write CSV, markdown and plots."""
    from dataclasses import replace

    from benchmarks.machine import machine_record
    from benchmarks.report import write_all

    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.cartpole_solve",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--presets", nargs="+", default=None, help="default: every preset")
    parser.add_argument("--seeds", type=int, default=5, help="how many seeds (default 5)")
    parser.add_argument(
        "--first-seed", type=int, default=0, help="seeds first .. first + N-1 (default 0)"
    )
    parser.add_argument("--steps", type=int, default=50_000, help="env-step budget per run")
    parser.add_argument(
        "--stop-at-solve", action="store_true", help="end each run at its first solve"
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config field of every preset, e.g. --set returns.n_step=5",
    )
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.steps < 1 or args.first_seed < 0:
        parser.error("--seeds and --steps must be >= 1, --first-seed >= 0")
    presets = args.presets
    if presets is None:
        from dqnlib.presets import available_presets

        presets = available_presets(ENV_ID)
    budget = replace(SUITES["full"], solve_seeds=args.seeds, solve_steps=args.steps)
    machine = machine_record()
    comparison = preset_comparison(
        presets, budget, args.first_seed, args.stop_at_solve, args.overrides
    )
    result = run_comparison(comparison, rounds=args.seeds)
    for path in write_all([result], machine, args.out, "cartpole_solve"):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
