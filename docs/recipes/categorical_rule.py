"""A distributional rule: a [batch, n_actions, n_atoms] network output and C51's projection.

The network's ``forward`` gives expected Q-values (what acting and evaluation use); the rule
calls its ``distribution`` method for the atoms. Passed to ``build_trainer`` as objects.
"""

import torch
import torch.nn.functional as F
from torch import nn

import dqnlib
from dqnlib import build_trainer
from dqnlib.update_rule import RuleOutput


class CategoricalNet(nn.Module):
    """Logits over ``support`` for every action; forward = the expected value per action."""

    def __init__(self, obs_dim: int, n_actions: int, support: torch.Tensor) -> None:
        super().__init__()
        self.n_actions, self.n_atoms = n_actions, len(support)
        self.body = nn.Sequential(nn.Linear(obs_dim, 64), nn.ReLU(),
                                  nn.Linear(64, n_actions * len(support)))  # fmt: skip
        self.register_buffer("support", support)

    def distribution(self, obs: torch.Tensor) -> torch.Tensor:
        return self.body(obs.float()).view(-1, self.n_actions, self.n_atoms)  # [B, A, N]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (self.distribution(obs).softmax(-1) * self.support).sum(-1)  # [B, A]


def project(support, next_probs, reward, discount):
    """Bellemare et al. 2017: the distribution of r + discount * z, put back on ``support``."""
    v_min, v_max, n = support[0], support[-1], len(support)
    shifted = (reward[:, None] + discount[:, None] * support[None]).clamp(v_min, v_max)
    b = (shifted - v_min) / ((v_max - v_min) / (n - 1))
    lower, upper = b.floor().long(), b.ceil().long()
    same = (lower == upper).float()  # b on an atom: all its mass goes there
    out = torch.zeros_like(next_probs)
    out.scatter_add_(1, lower, next_probs * (upper.float() - b + same))
    out.scatter_add_(1, upper, next_probs * (b - lower.float()))
    return out


class CategoricalRule:
    """Cross-entropy between the projected target distribution (Double selection of a') and
    the online distribution of the taken action; priorities are the per-row cross-entropy."""

    uses_target = True

    def target(self, online, target, batch):
        with torch.no_grad():
            best = online(batch.next_obs).argmax(1)
            rows = torch.arange(len(best))
            probs = target.distribution(batch.next_obs).softmax(-1)[rows, best]
            return project(target.support, probs, batch.reward, batch.discount)

    def __call__(self, online, target, batch, with_stats=False):
        wanted = self.target(online, target, batch)
        logits = online.distribution(batch.obs)[torch.arange(len(wanted)), batch.action.long()]
        cross_entropy = -(wanted * F.log_softmax(logits, -1)).sum(1)
        weights = batch.weights
        loss = cross_entropy.mean() if weights is None else (weights * cross_entropy).mean()
        stats = {"cross_entropy": cross_entropy.detach().mean()} if with_stats else {}
        return RuleOutput(loss, cross_entropy.detach(), stats)

    def priorities(self, online, target, batch):
        with torch.no_grad():
            wanted = self.target(online, target, batch)
            logits = online.distribution(batch.obs)[torch.arange(len(wanted)), batch.action]
            return -(wanted * F.log_softmax(logits, -1)).sum(1)


if __name__ == "__main__":
    # By hand: r + z on atoms (0, 1, 2) with all next mass on atom 0 lands at 0.5: half each.
    support = torch.tensor([0.0, 1.0, 2.0])
    projected = project(support, torch.tensor([[1.0, 0.0, 0.0]]), torch.tensor([0.5]),
                        torch.tensor([1.0]))  # fmt: skip
    assert torch.allclose(projected, torch.tensor([[0.5, 0.5, 0.0]]))

    config = dqnlib.resolve_config(
        "CartPole-v1", "ddqn", seed=0, steps=1_500,
        overrides=["eval.every_steps=0", "early_stop.threshold=null", "replay.sampler=prioritized"],
    )  # fmt: skip
    atoms = torch.linspace(0.0, 100.0, 51)
    trainer = build_trainer(
        config,
        network=lambda space, n_actions: CategoricalNet(space.shape[0], n_actions, atoms),
        update_rule=CategoricalRule(),
        progress=False,
    )
    first = [p.clone() for p in trainer.agent.q_network.parameters()]
    trainer.run()
    stats = trainer.agent.update(with_stats=True)  # one more step, with its stats read
    assert torch.isfinite(torch.tensor(stats.loss)) and stats.cross_entropy > 0
    assert any(
        not torch.equal(a, b)
        for a, b in zip(first, trainer.agent.q_network.parameters(), strict=True)
    )
    assert trainer.config.objects["rule"].endswith("CategoricalRule")  # recorded honestly
    print(f"C51-style rule: {trainer.agent.num_updates} updates, cross-entropy {stats.loss:.3f}")
