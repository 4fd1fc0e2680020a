"""C51, QR-DQN and IQN by name: a distribution per action, its mean for acting and export."""

import numpy as np
import torch

import dqnlib
from dqnlib import build_trainer

if __name__ == "__main__":
    # 600 steps, learning from step 300: about 40 updates each
    SHORT = ["eval.every_steps=0", "early_stop.threshold=null", "train.learning_starts=300"]
    obs = np.zeros((3, 4), dtype=np.float32)
    for preset in ("c51", "qr-dqn", "iqn"):
        config = dqnlib.resolve_config("CartPole-v1", preset, seed=0, steps=600, overrides=SHORT)
        trainer = build_trainer(config, progress=False)
        trainer.run()
        net = trainer.agent.q_network.eval()
        with torch.no_grad():
            x = torch.as_tensor(obs)
            if preset == "c51":  # logits over the support [0, 100]
                dist = net.distribution(x)  # [3, 2 actions, 51 atoms]
                mean = (dist.softmax(-1) * net.support).sum(-1)
            elif preset == "qr-dqn":  # values at the fractions (2i + 1) / 64
                dist = net.distribution(x)  # [3, 2, 32]
                mean = dist.mean(-1)
            else:  # values at fractions of our choosing; eval mode acts on K fixed midpoints
                taus = dqnlib.networks.midpoint_fractions(8).expand(3, -1)
                dist = net.distribution(x, taus)  # [3, 2, 8]
                mean = dist.mean(-1)
            assert torch.allclose(net(x), mean, atol=1e-5)  # forward = the expected Q
        assert (trainer.agent.predict(obs) == mean.argmax(1).numpy()).all()
        stats = trainer.agent.update(with_stats=True)
        print(f"{preset}: distribution {list(dist.shape)}, loss {stats.loss:.3f}, "
              f"max |Q| {stats.q_max_abs:.1f}")  # fmt: skip
