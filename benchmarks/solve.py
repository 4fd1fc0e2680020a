"""The cross-library CartPole-v1 time-to-solve comparison (one round per seed)."""

from __future__ import annotations

from benchmarks.budgets import Budget
from benchmarks.cartpole_solve import BEST_PRESET, DEFAULT_PRESET, dqnlib_solve
from benchmarks.harness import Comparison, Contender
from benchmarks.solve_peers import sb3_solve, tianshou_solve
from benchmarks.solve_protocol import ENV_ID, UNITS


def comparisons(budget: Budget) -> list[Comparison]:
    """dqnlib's best preset (and, with several seeds, the default preset) vs SB3 (zoo
    hyperparameters) vs Tianshou (its CartPole example)."""
    # The default preset only where several seeds make its median mean something: the quick
    # suite's one seed must stay inside its 10 minutes.
    default = (
        [Contender(f"dqnlib:{DEFAULT_PRESET}", dqnlib_solve(DEFAULT_PRESET, budget))]
        if budget.solve_seeds > 1
        else []
    )
    return [
        Comparison(
            "cartpole_solve",
            f"{ENV_ID}: env steps and training seconds (evaluation excluded) until the greedy "
            f"eval ({budget.eval_episodes} episodes every {budget.eval_every} steps) first "
            f"reaches {budget.solve_threshold:g}; stability = share of later evals that stay "
            f">= {budget.solve_threshold:g}. Budget {budget.solve_steps} steps; a round is a seed.",
            UNITS,
            [
                Contender(f"dqnlib:{BEST_PRESET}", dqnlib_solve(BEST_PRESET, budget)),
                *default,
                Contender("sb3-zoo", sb3_solve(budget)),
                Contender("tianshou", tianshou_solve(budget)),
            ],
            reference=f"dqnlib:{BEST_PRESET}",
        )
    ]
