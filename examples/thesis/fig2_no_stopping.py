"""Thesis Fig. 2: Double DQN on CartPole-v1 trained without stopping.

The score builds up to 500, holds, then drops and builds back up (over-training).

python -m examples.thesis.fig2_no_stopping --seeds 10
"""

from collections.abc import Sequence

from examples.thesis.common import Condition, Experiment, parse_args, run_experiment

EXPERIMENT = Experiment(
    "fig2_no_stopping",
    "Double DQN on CartPole-v1, learning never stops (thesis Fig. 2)",
    (Condition("DDQN, never stops learning", "ddqn"),),
)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(__doc__, argv)
    run_experiment(EXPERIMENT, range(args.seeds), args.steps)


if __name__ == "__main__":
    main()
