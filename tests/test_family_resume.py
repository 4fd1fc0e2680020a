"""The modern family resumes exactly: noise, sampled fractions and rollouts are checkpointed."""

import pytest
from resume_helpers import assert_resumes_bitwise

from dqnlib import build_trainer
from dqnlib.presets import resolve_config

SMALL = [
    "network.hidden_sizes=[32]",
    "eval.every_steps=600",
    "eval.episodes=2",
    "early_stop.threshold=null",
    "checkpoint.every_steps=700",
    "checkpoint.keep=5",
    "train.learning_starts=200",
    "train.log_every_updates=50",
]
FAMILIES = {
    "rainbow": ["network.head_args.atoms=11", "network.head_args.v_min=0",
                "network.head_args.v_max=100"],  # noisy + C51 + dueling + PER + 3-step
    "m-iqn": ["agent.rule.args.n=8", "agent.rule.args.n_target=8",
              "network.head_args.acting_samples=4"],  # sampled fractions in every forward
    "pqn": ["train.num_envs=1", "learner.args.length=50"],  # a rollout caught mid-way
}  # fmt: skip


LONG = ("m-iqn", "rainbow")
"""Families whose resume check runs in the slow tier (a minute or more each)."""


@pytest.mark.parametrize(
    "preset",
    [
        pytest.param(p, marks=[pytest.mark.long] if p in ("m-iqn", "rainbow") else [])
        for p in FAMILIES
    ],
    ids=list(FAMILIES),
)
def test_a_resumed_run_reproduces_the_uninterrupted_run_bitwise(tmp_path, preset):
    config = resolve_config("CartPole-v1", preset, seed=4, steps=2100,
                            overrides=[*SMALL, *FAMILIES[preset]])  # fmt: skip
    assert 700 <= assert_resumes_bitwise(config, tmp_path) < 1400


def test_the_same_seed_gives_the_same_noisy_run_whatever_ran_before():
    """torch's generator (noise, fractions, shuffles) follows config.seed, not what the
    process drew before building the trainer."""
    import torch

    config = resolve_config("CartPole-v1", "rainbow", seed=5, steps=400,
                            overrides=[*SMALL, *FAMILIES["rainbow"]])  # fmt: skip
    weights = []
    for noise_before in (0, 1000):
        torch.rand(noise_before)  # another test, another library: the global stream moves on
        trainer = build_trainer(config, progress=False)
        trainer.run()
        weights.append(trainer.agent.q_network.state_dict())
    for name, value in weights[0].items():
        assert torch.equal(value, weights[1][name]), name
