"""Each of the modern family learns CartPole-v1 to a greedy 475 within a stated budget.

The presets are the CartPole-v1 ones (docs/family/); seed 0; a greedy evaluation of 10
episodes every 1,000 env steps, the run stopping at the first mean >= 475. Budgets leave room
over the steps seed 0 needed in benchmarks/results/family.md (its own evaluation protocol,
five seeds); IQN, M-IQN and Rainbow take a minute or more and run in the slow tier.
"""

import pytest
from learning_seeds import seed

from dqnlib.build import build_trainer
from dqnlib.callbacks import Callback
from dqnlib.presets import resolve_config

LONG = pytest.mark.long  # a minute or more: the slow tier (pytest -m "soak or long")
BUDGETS = {  # preset -> env steps allowed (seed 0 needed, in benchmarks/results/family.md)
    "c51": 5_000,  # 2,000
    "qr-dqn": 5_000,  # 2,000
    "m-dqn": 3_000,  # 1,000
    "pqn": 4_000,  # 3,000
    "iqn": 5_000,  # 1,000 (an IQN update costs about three DQN ones)
    "m-iqn": 4_000,  # 1,000
    "rainbow": 15_000,  # 7,000
}
TIER = {"iqn": [LONG], "m-iqn": [LONG], "rainbow": [LONG]}
NOISY = ["network.noisy=true", "exploration.eps_start=0", "exploration.eps_end=0"]


class Evaluations(Callback):
    def __init__(self) -> None:
        self.means: list[float] = []

    def on_eval(self, trainer, result) -> None:
        self.means.append(result.mean)


def solve(preset: str, budget: int, overrides: list[str] = ()) -> tuple[int, list[float]]:
    config = resolve_config(
        "CartPole-v1", preset, seed=seed(0), steps=budget,
        overrides=["early_stop.action=stop", "checkpoint.every_steps=0", *overrides],
    )  # fmt: skip
    evaluations = Evaluations()
    trainer = build_trainer(config, callbacks=[evaluations], progress=False)
    state = trainer.run()
    return state.step, evaluations.means


@pytest.mark.learning
@pytest.mark.parametrize(
    "preset", [pytest.param(p, marks=TIER.get(p, [])) for p in BUDGETS], ids=list(BUDGETS)
)
def test_the_preset_reaches_a_greedy_475(preset):
    steps, means = solve(preset, BUDGETS[preset])
    assert means and means[-1] >= 475, f"{preset}: evaluations {means} within {steps} steps"


@LONG
@pytest.mark.learning
def test_noisy_nets_alone_explore_enough_to_learn():
    """Epsilon 0 from the first step: every exploratory action comes from the noise (on the
    `-scaled` network alone, without Rainbow's PER, C51 and n-step)."""
    steps, means = solve("dueling-ddqn-scaled", 15_000, NOISY)
    assert means and means[-1] >= 475, f"evaluations {means} within {steps} steps"
