"""Thesis Figs. 3 and 4: DQN and Double DQN with optimal policy extraction.

Learning stops once 5 training episodes in a row reach 500 (early_stop.action=freeze: the
frozen policy keeps playing, epsilon-greedy at the 0.02 floor, so the figure shows what it
scores afterwards).

python -m examples.thesis.fig3_4_early_stopping --seeds 10
"""

from collections.abc import Sequence

from examples.thesis.common import SOLVE_STREAK, Condition, Experiment, parse_args, run_experiment

FREEZE = (
    "early_stop.threshold=500",
    f"early_stop.times_in_a_row={SOLVE_STREAK}",
    "early_stop.source=train",
    "early_stop.action=freeze",
)
EXPERIMENT = Experiment(
    "fig3_4_early_stopping",
    "Learning frozen once 500 is reached 5 times in a row (thesis Figs. 3, 4)",
    (
        Condition("DQN, frozen after 5 x 500", "dqn", FREEZE),
        Condition("DDQN, frozen after 5 x 500", "ddqn", FREEZE),
    ),
)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(__doc__, argv)
    run_experiment(EXPERIMENT, range(args.seeds), args.steps)


if __name__ == "__main__":
    main()
