"""The thesis' partitioned memory against uniform and prioritized replay on CartPole-v1.

Double DQN with four replays: uniform; prioritized (PER); the failure partition (terminal
transitions kept in a 5,000-slot memory that supplies 8 of every 64-transition batch) over a
uniform main memory; and the failure partition with prioritized sampling everywhere. Measured:
steps to solve (5 x 500 in a row), stability after solving and wall-clock cost per env step.

python -m examples.thesis.partitioned_memory --seeds 10
"""

from collections.abc import Sequence

from examples.thesis.common import Condition, Experiment, parse_args, run_experiment

PER = ("replay.sampler=prioritized", "replay.beta_steps=30000")
EXPERIMENT = Experiment(
    "partitioned_memory",
    "Replay memories compared on CartPole-v1 (Double DQN)",
    (
        Condition("uniform", "ddqn"),
        Condition("prioritized", "ddqn", PER),
        Condition("failure partition", "ddqn-failure"),
        Condition("failure partition + prioritized", "ddqn-failure", PER),
    ),
)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(__doc__, argv)
    run_experiment(EXPERIMENT, range(args.seeds), args.steps)


if __name__ == "__main__":
    main()
