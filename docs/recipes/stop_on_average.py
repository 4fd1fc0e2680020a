"""A custom callback: watch training episodes and stop once their moving average is high enough.

Callbacks subclass ``dqnlib.training.callbacks.Callback`` and override the hooks they need;
they steer the loop through ``trainer.state`` (``stop``, ``learning``) and save their progress in
``state_dict`` so a checkpointed run resumes where it was.
"""

from collections import deque

from dqnlib import build_trainer
from dqnlib.presets import resolve_config
from dqnlib.training.callbacks import Callback


class StopOnMovingAverage(Callback):
    """End training when the mean return of the last ``window`` episodes reaches ``threshold``."""

    def __init__(self, threshold: float, window: int = 10) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.threshold = threshold
        self.returns: deque[float] = deque(maxlen=window)
        self.stopped_at: int | None = None

    def on_episode_end(self, trainer, episode) -> None:
        if episode.random:  # fully random episodes say nothing about the policy
            return
        self.returns.append(episode.episode_return)
        full = len(self.returns) == self.returns.maxlen
        if full and sum(self.returns) / len(self.returns) >= self.threshold:
            self.stopped_at = trainer.state.step
            trainer.state.stop = True

    def state_dict(self) -> dict:
        return {"returns": list(self.returns), "stopped_at": self.stopped_at}

    def load_state_dict(self, state: dict) -> None:
        self.returns.extend(state["returns"])
        self.stopped_at = state["stopped_at"]


if __name__ == "__main__":
    config = resolve_config(
        "CartPole-v1", "ddqn", seed=0, steps=5_000,
        overrides=["eval.every_steps=0", "early_stop.threshold=null", "network.hidden_sizes=[32]"],
    )  # fmt: skip
    watcher = StopOnMovingAverage(threshold=30.0, window=5)
    trainer = build_trainer(config, callbacks=[watcher], progress=False)  # no run_dir: no files
    state = trainer.run()
    print(f"stopped at step {watcher.stopped_at} after {state.episodes} episodes")
    assert watcher.stopped_at == state.step < 5_000  # random play averages ~22 on CartPole
    assert sum(watcher.returns) / 5 >= 30.0
