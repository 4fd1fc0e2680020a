"""Double DQN on CartPole-v1: the library's agent and loop, wired by hand from its parts.

python examples/cartpole_ddqn.py --steps 30000
"""

import argparse

import gymnasium as gym
import numpy as np
import torch

from dqnlib.agents import DQNAgent
from dqnlib.builders import make_vec_env
from dqnlib.collector import Collector
from dqnlib.exploration import EpsilonGreedy
from dqnlib.math.targets import DoubleDQNTarget
from dqnlib.networks import build_q_network
from dqnlib.replay import ReplayBuffer, UniformSampler
from dqnlib.schedules import Linear
from dqnlib.target_update import HardUpdate
from dqnlib.training.callbacks import EvalCallback
from dqnlib.training.trainer import TrainConfig, Trainer

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--steps", type=int, default=30_000, help="env steps to train for")
parser.add_argument("--seed", type=int, default=0, help="seed of every random part")
args = parser.parse_args()

torch.set_num_threads(1)  # small networks run fastest on one thread
torch.set_flush_denormal(True)  # Adam state of tiny gradients goes denormal: slow on a CPU
torch.manual_seed(args.seed)
env = make_vec_env("CartPole-v1", num_envs=1)
obs_space, n_actions = env.single_observation_space, int(env.single_action_space.n)

agent = DQNAgent(
    build_q_network(obs_space, n_actions, hidden_sizes=(256, 256)),
    n_actions,
    ReplayBuffer(50_000, obs_space.shape, obs_space.dtype, sampler=UniformSampler(seed=args.seed)),
    target_rule=DoubleDQNTarget(),  # r + discount * Q_target(s', argmax_a Q_online(s', a))
    target_updater=HardUpdate(200),
    exploration=EpsilonGreedy(Linear(1.0, 0.02, 5_000), seed=args.seed),
    grad_clip_norm=10.0,
)
# The collector steps the env with the agent and hands the replay 3-step transitions.
collector = Collector(env, agent, agent.replay, n_step=3, gamma=0.99, seed=args.seed)
evaluation = EvalCallback(lambda: gym.make("CartPole-v1"), every_steps=5_000, episodes=10)
trainer = Trainer(agent, collector, TrainConfig(total_steps=args.steps, learning_starts=500),
                  callbacks=[evaluation])  # fmt: skip
state = trainer.run()

for result in evaluation.history:
    print(f"step {result.step:6d}: greedy return {result.mean:6.1f} +- {result.std:5.1f}")
print(f"{state.episodes} episodes, {agent.num_updates} updates, {state.train_seconds:.1f} s")
print("greedy actions for 3 start states:", agent.predict(np.zeros((3, 4), np.float32)))
