"""M-DQN and M-IQN by name, with the Munchausen terms checked by hand on one transition."""

import math

import torch

import dqnlib
from dqnlib import build_trainer
from dqnlib.math.munchausen import Munchausen

if __name__ == "__main__":
    m = Munchausen(alpha=0.9, temperature=1.0, l0=-1.0)
    q_s = torch.tensor([[0.0, 0.0]])  # pi(.|s) = (1/2, 1/2): temperature * log pi = -0.69 > l0
    q_next = torch.tensor([[0.0, 0.0]])  # soft value of s' = 0 - 1 * log(1/2) = log 2
    target = m.target(torch.tensor([1.0]), torch.tensor([0.5]), torch.tensor([1]), q_s, q_next)
    expected = 1.0 + 0.9 * math.log(0.5) + 0.5 * math.log(2.0)
    assert torch.allclose(target, torch.tensor([expected]))

    ALPHA = {"m-dqn": "agent.rule.args.alpha=0.8",  # M-IQN keeps the terms under munchausen
             "m-iqn": "agent.rule.args.munchausen.alpha=0.8"}  # fmt: skip
    for preset, alpha in ALPHA.items():
        config = dqnlib.resolve_config(
            "CartPole-v1", preset, seed=0, steps=700,
            overrides=["eval.every_steps=0", "early_stop.threshold=null", alpha],
        )  # fmt: skip
        trainer = build_trainer(config, progress=False)
        trainer.run()
        rule = trainer.agent.update_rule
        assert rule.munchausen.alpha == 0.8
        print(f"{preset}: {rule!r} ran {trainer.agent.num_updates} updates")
    print(f"target by hand {expected:.4f}")
