"""Dueling Double DQN on CartPole-v1 from the stored preset, with CSV logs and a plot.

python examples/cartpole_dueling_ddqn.py --steps 30000 --run-dir runs/dueling
"""

import argparse

from dqnlib import build_trainer
from dqnlib.presets import resolve_config
from dqnlib.visual.plots import plot_runs

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--steps", type=int, default=30_000, help="env steps to train for")
parser.add_argument("--seed", type=int, default=0, help="seed of every random part")
parser.add_argument("--run-dir", default="runs/cartpole-dueling-ddqn", help="where logs go")
args = parser.parse_args()

# The preset file dqnlib/presets/CartPole-v1.json holds the hyperparameters; any field can be
# overridden here as "key=value", exactly like `dqnlib train --set`.
config = resolve_config(
    "CartPole-v1", "dueling-ddqn", seed=args.seed, steps=args.steps,
    overrides=["network.dueling_aggregator=mean"],  # Q = V + (A - mean_a A), the thesis' head
)  # fmt: skip
print(config.to_json())
trainer = build_trainer(config, args.run_dir, progress=False)
state = trainer.run()

figure = plot_runs([args.run_dir], f"{args.run_dir}/episodes.png", title="Dueling DDQN")
print(f"{state.episodes} episodes in {state.step} steps; logs in {args.run_dir}, plot {figure}")
