"""Every thesis experiment, one seed at a time, most telling conditions first.

After every run all figures and tables are rewritten from the finished runs, so stopping this
command at any point leaves consistent (if smaller) results.

python -m examples.thesis.run_all --seeds 10
python -m examples.thesis.run_all --seeds 10 --report-only   # rewrite outputs, train nothing
"""

from examples.thesis import (
    fig2_no_stopping,
    fig3_4_early_stopping,
    fig5_exploration,
    partitioned_memory,
)
from examples.thesis.common import parse_args, report, run_one

EXPERIMENTS = (
    fig2_no_stopping.EXPERIMENT,
    fig3_4_early_stopping.EXPERIMENT,
    fig5_exploration.EXPERIMENT,
    partitioned_memory.EXPERIMENT,
)
PARTITIONED = partitioned_memory.EXPERIMENT.conditions
EXPLORING = fig5_exploration.EXPERIMENT.conditions
FROZEN = fig3_4_early_stopping.EXPERIMENT.conditions
#: Uniform DDQN, failure partition, random episodes, frozen DDQN, PER, partition + PER,
#: epsilon floor, frozen DQN.
PRIORITY = (
    *PARTITIONED[0::2],
    EXPLORING[1],
    FROZEN[1],
    *PARTITIONED[1::2],
    EXPLORING[2],
    FROZEN[0],
)


def main() -> None:
    args = parse_args(__doc__, report_only=True)
    seeds = range(args.seeds)
    if args.report_only:
        for experiment in EXPERIMENTS:
            report(experiment, seeds, args.steps)
        return
    for seed in seeds:
        for condition in PRIORITY:
            run_one(condition, seed, args.steps)
            for experiment in EXPERIMENTS:
                report(experiment, seeds, args.steps)


if __name__ == "__main__":
    main()
