"""Each of the modern family learns CartPole-v1: a greedy evaluation reaches a stated level
within a stated budget, on any seed.

The presets are the CartPole-v1 ones (docs/family/); a greedy evaluation of 10 episodes every
1,000 env steps, the run stopping at the first mean >= the level. Levels and budgets come
from the five seeds of benchmarks/results/family.md (the curves in family_raw.csv, the same
protocol), with room: each level is far above what a network that does not learn plays (about
10) and below what every one of those seeds reached, in at least twice the steps the slowest seed
needed (Rainbow: 20,000 for its 15,000). Solving (475) is the benchmark's claim over five
seeds, not one seed's here: seed 0's steps to 475 do not carry over to other seeds (C51 took
2,000 to 11,000; Rainbow solved 3 of 5 within 20,000). IQN, M-IQN and Rainbow take a minute
or more and run in the slow tier.
"""

import pytest
from learning_seeds import seed

from dqnlib import build_trainer
from dqnlib.presets import resolve_config
from dqnlib.training.callbacks import Callback

LONG = pytest.mark.long  # a minute or more: the slow tier (pytest -m "soak or long")
LEVELS = {  # preset -> (greedy level, env steps allowed): where the slowest seed reached it
    "c51": (200, 3_000),  # step 1,000 (every seed >= 279)
    "qr-dqn": (200, 3_000),  # 1,000 (>= 341)
    "m-dqn": (200, 3_000),  # 1,000 (>= 246)
    "pqn": (200, 6_000),  # 3,000 (162 and 164 at 2,000)
    "iqn": (200, 5_000),  # 2,000 (158 at 1,000)
    "m-iqn": (200, 5_000),  # 2,000 (48 at 1,000)
    "rainbow": (180, 20_000),  # 15,000 (188; 3 of 5 solve within 20,000)
}
TIER = {"iqn": [LONG], "m-iqn": [LONG], "rainbow": [LONG]}
# Untrained, the networks play 9 to 76 greedy on seeds 0-11 (learning rate 0; most about 10),
# but PQN's on seed 0 already plays 491: a run there passes without learning.
BASE_SEED = {"pqn": 1}
NOISY = ["network.noisy=true", "exploration.eps_start=0", "exploration.eps_end=0"]


class Evaluations(Callback):
    def __init__(self) -> None:
        self.means: list[float] = []

    def on_eval(self, trainer, result) -> None:
        self.means.append(result.mean)


def learn(preset: str, level: float, budget: int, overrides: list[str] = ()) -> list[float]:
    """The greedy evaluations of a run that stops at the first one >= level."""
    config = resolve_config(
        "CartPole-v1", preset, seed=seed(BASE_SEED.get(preset, 0)), steps=budget,
        overrides=["early_stop.action=stop", f"early_stop.threshold={level}",
                   "checkpoint.every_steps=0", *overrides],
    )  # fmt: skip
    evaluations = Evaluations()
    build_trainer(config, callbacks=[evaluations], progress=False).run()
    return evaluations.means


@pytest.mark.learning
@pytest.mark.parametrize(
    "preset", [pytest.param(p, marks=TIER.get(p, [])) for p in LEVELS], ids=list(LEVELS)
)
def test_the_preset_learns_to_its_level(preset):
    level, budget = LEVELS[preset]
    means = learn(preset, level, budget)
    assert means and max(means) >= level, f"{preset}: evaluations {means} within {budget} steps"


@LONG
@pytest.mark.learning
def test_noisy_nets_alone_explore_enough_to_learn():
    """Epsilon 0 from the first step: every exploratory action comes from the noise (on the
    `-scaled` network alone, without Rainbow's PER, C51 and n-step). Seed 0 solved (475)
    within 15,000 steps, seeds 1 and 2 did not (at most 166 and 249): the level is 100, which
    those reached at 3,000 and 1,000 steps (untrained networks play about 10)."""
    means = learn("dueling-ddqn-scaled", 100, 15_000, NOISY)
    assert means and max(means) >= 100, f"evaluations {means} within 15,000 steps"
