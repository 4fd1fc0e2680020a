"""The thesis' partitioned memory on CartPole-v1: failures get their own small memory and a
fixed share of every batch, so the rare terminal transitions are never drowned out.

    python examples/cartpole_failure_partition.py --steps 30000
"""

import argparse

import gymnasium as gym
import torch

from dqnlib.agents import DQNAgent
from dqnlib.builders import make_vec_env
from dqnlib.collector import Collector
from dqnlib.exploration import EpsilonGreedy
from dqnlib.math.targets import DoubleDQNTarget
from dqnlib.networks import build_q_network
from dqnlib.replay import Partition, PartitionedReplay, ReplayBuffer, route_terminated
from dqnlib.schedules import Linear
from dqnlib.training.callbacks import EvalCallback
from dqnlib.training.trainer import TrainConfig, Trainer

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--steps", type=int, default=30_000, help="env steps to train for")
parser.add_argument("--seed", type=int, default=0, help="seed of every random part")
args = parser.parse_args()

torch.set_num_threads(1)
torch.set_flush_denormal(True)  # Adam state of tiny gradients goes denormal: slow on a CPU
torch.manual_seed(args.seed)
env = make_vec_env("CartPole-v1", num_envs=1)
obs_space, n_actions = env.single_observation_space, int(env.single_action_space.n)

# One big memory for ordinary transitions, one small one for failures (the pole fell or the
# cart left the track: `terminated`); 8 of every 64 sampled transitions are failures.
main = ReplayBuffer(50_000, obs_space.shape, obs_space.dtype, seed=args.seed)
failures = Partition("failure", capacity=5_000, share=8, route=route_terminated)
replay = PartitionedReplay(main, [failures], seed=args.seed)

agent = DQNAgent(
    build_q_network(obs_space, n_actions, hidden_sizes=(256, 256)),
    n_actions,
    replay,
    target_rule=DoubleDQNTarget(),
    exploration=EpsilonGreedy(Linear(1.0, 0.02, 5_000), seed=args.seed),
)
# The collector steps the env with the agent and hands the replay 3-step transitions,
# which the partitioned memory routes.
collector = Collector(env, agent, replay, n_step=3, gamma=0.99, seed=args.seed)
evaluation = EvalCallback(lambda: gym.make("CartPole-v1"), every_steps=5_000, episodes=10)
trainer = Trainer(agent, collector, TrainConfig(total_steps=args.steps, learning_starts=500),
                  callbacks=[evaluation])  # fmt: skip
trainer.run()

for result in evaluation.history:
    print(f"step {result.step:6d}: greedy return {result.mean:6.1f}")
print("transitions held per part:", replay.fill_levels())
batch = replay.sample(64)
print(f"a batch of 64 holds {int((batch.discount == 0).sum())} terminal transitions")
