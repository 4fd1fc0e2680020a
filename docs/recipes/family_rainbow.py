"""Rainbow as a preset, beside what only dqnlib has: the thesis' failure partition."""

import dqnlib
from dqnlib import build_trainer
from dqnlib.replay import PartitionedReplay

if __name__ == "__main__":
    config = dqnlib.resolve_config(
        "CartPole-v1", "rainbow", seed=0, steps=900,
        overrides=[
            "eval.every_steps=0", "early_stop.threshold=null",
            'replay.partitions=[{"name": "failure", "capacity": 2000, "share": 8, '
            '"route": "terminated"}]',
        ],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    net, replay = config.network, trainer.agent.replay
    assert (net.head, net.dueling, net.noisy) == ("categorical", True, True)
    assert config.returns.n_step == 3 and config.replay.sampler.name == "prioritized"
    assert isinstance(replay, PartitionedReplay)
    trainer.run()
    batch = replay.sample(64, trainer.state.step)
    failures = int((batch.partition == 1).sum())
    print(f"Rainbow + failure partition: {trainer.agent.num_updates} updates; a batch holds "
          f"{failures} failures of 64; fill {replay.fill_levels()}")  # fmt: skip
