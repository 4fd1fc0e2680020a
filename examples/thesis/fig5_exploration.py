"""Thesis Fig. 5: Double DQN that keeps learning but keeps exploring.

Every 25th episode is played fully at random (the thesis' run), and the alternative the thesis
names but did not run: a higher epsilon floor (0.1 instead of 0.02).

python -m examples.thesis.fig5_exploration --seeds 10
"""

from collections.abc import Sequence

from examples.thesis.common import Condition, Experiment, parse_args, run_experiment

RANDOM_EVERY_25 = "exploration.random_episode_every=25"
EXPERIMENT = Experiment(
    "fig5_exploration",
    "Exploring after the optimum is found (thesis Fig. 5)",
    (
        Condition("DDQN, never stops learning", "ddqn"),
        Condition(
            "DDQN + a random episode every 25", "ddqn", ("exploration.random_episode_every=25",)
        ),
        Condition("DDQN + epsilon floor 0.1", "ddqn", ("exploration.eps_end=0.1",)),
    ),
)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(__doc__, argv)
    run_experiment(EXPERIMENT, range(args.seeds), args.steps)


if __name__ == "__main__":
    main()
