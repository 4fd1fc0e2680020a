"""PQN: rollouts of parallel envs, Q(lambda) returns, epochs of minibatches; no replay memory
and no target network."""

import dqnlib
from dqnlib import build_trainer
from dqnlib.training.rollout import RolloutBuffer, RolloutSchedule

if __name__ == "__main__":
    config = dqnlib.resolve_config(
        "CartPole-v1", "pqn", seed=0, steps=4_000,
        overrides=["eval.every_steps=0", "early_stop.threshold=null"],
    )  # fmt: skip
    trainer = build_trainer(config, progress=False)
    schedule = trainer.schedule
    assert isinstance(schedule, RolloutSchedule) and isinstance(trainer.replay, RolloutBuffer)
    assert trainer.agent.target_network is None  # the rule says uses_target = False
    state = trainer.run()
    rollouts = state.step // (schedule.length * config.train.num_envs)
    assert trainer.agent.num_updates == rollouts * schedule.epochs * schedule.minibatches
    rate = state.step / state.train_seconds
    print(f"PQN: {state.step} env steps in {rollouts} rollouts of {config.train.num_envs} envs, "
          f"{trainer.agent.num_updates} updates, {rate:,.0f} env steps/s")  # fmt: skip
