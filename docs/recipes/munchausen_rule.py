"""A custom update rule: Munchausen-DQN (Vieillard et al. 2020), written from scratch and
registered by name (dqnlib ships it as ``agent.rule=munchausen``; this shows the seam).

The rule sees the whole batch and both networks, so it can evaluate the target network at the
current observation s and use the policy's log-probabilities there: no change to the agent.
"""

import torch
from torch import nn

import dqnlib
from dqnlib import build_trainer
from dqnlib.math import taken
from dqnlib.math.losses import huber_loss
from dqnlib.update_rule import RuleOutput, TensorBatch


class MunchausenRule:
    """y = r + alpha * clip(tau * log pi(a|s), l0, 0)
         + discount * sum_a' pi(a'|s') * (q'(s', a') - tau * log pi(a'|s')),
    with pi = softmax(q' / tau) of the target network q'."""

    uses_target = True  # the agent keeps a target network and syncs it

    def __init__(self, alpha: float = 0.9, tau: float = 0.03, l0: float = -1.0) -> None:
        self.alpha, self.tau, self.l0 = alpha, tau, l0

    def log_policy(self, q: torch.Tensor) -> torch.Tensor:
        return torch.log_softmax(q / self.tau, dim=1)

    def target(self, target: nn.Module, batch: TensorBatch) -> torch.Tensor:
        with torch.no_grad():
            log_pi_s = self.log_policy(target(batch.obs))  # the target net at s
            bonus = (self.tau * taken(log_pi_s, batch.action)).clamp(self.l0, 0.0)
            q_next = target(batch.next_obs)
            log_pi_next = self.log_policy(q_next)
            soft_value = (log_pi_next.exp() * (q_next - self.tau * log_pi_next)).sum(1)
            return batch.reward + self.alpha * bonus + batch.discount * soft_value

    def __call__(self, online, target, batch, with_stats=False):
        loss, td_error = huber_loss(taken(online(batch.obs), batch.action),
                                    self.target(target, batch), batch.weights)  # fmt: skip
        return RuleOutput(loss, td_error, {"td_error_mean_abs": td_error.abs().mean()}
                          if with_stats else {})  # fmt: skip

    def priorities(self, online, target, batch):
        with torch.no_grad():
            return self.target(target, batch) - taken(online(batch.obs), batch.action)


dqnlib.register("rule", "munchausen_recipe", MunchausenRule, replace=True)


if __name__ == "__main__":
    # Hand-checked target: one transition, two actions, the target net a fixed table.
    table = nn.Linear(2, 2, bias=False)
    with torch.no_grad():
        table.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0]]))  # q'(s) = s
    batch = TensorBatch(
        obs=torch.tensor([[0.0, 0.0]]),  # q'(s) = (0, 0): pi(a|s) = 1/2
        action=torch.tensor([1]),
        reward=torch.tensor([1.0]),
        discount=torch.tensor([0.5]),
        next_obs=torch.tensor([[0.0, 0.0]]),  # q'(s') = (0, 0): soft value = tau * log 2
    )
    rule = MunchausenRule(alpha=0.9, tau=1.0, l0=-1.0)
    log_half = torch.log(torch.tensor(0.5))
    expected = 1.0 + 0.9 * max(float(log_half), -1.0) + 0.5 * (0.0 - float(log_half))
    assert torch.allclose(rule.target(table, batch), torch.tensor([expected]))

    # Train it by name, with an argument set the way --set does (agent.rule.args.alpha=0.8).
    config = dqnlib.resolve_config(
        "CartPole-v1", "dueling-ddqn", seed=0, steps=1_500,
        overrides=["agent.rule=munchausen_recipe", "agent.rule.args.alpha=0.8",
                   "eval.every_steps=0", "early_stop.threshold=null"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    assert isinstance(trainer.agent.update_rule, MunchausenRule)
    assert trainer.agent.update_rule.alpha == 0.8
    trainer.run()
    assert trainer.config.to_dict()["agent"]["rule"] == {
        "name": "munchausen_recipe",
        "args": {"alpha": 0.8},
    }
    print(f"M-DQN: {trainer.agent.num_updates} updates; target by hand {expected:.4f}")
