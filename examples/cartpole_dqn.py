"""DQN on CartPole-v1, top to bottom, from dqnlib's parts (no trainer, no config files).

python examples/cartpole_dqn.py --steps 30000
"""

import argparse
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

from dqnlib.evaluation import evaluate
from dqnlib.exploration import epsilon_greedy, greedy
from dqnlib.math.losses import huber_loss
from dqnlib.math.targets import dqn_target
from dqnlib.networks import build_q_network
from dqnlib.replay import NStepInlet, ReplayBuffer, UniformSampler
from dqnlib.schedules import Linear
from dqnlib.target_update import HardUpdate


@dataclass
class Args:
    steps: int = 30_000  # env steps to train for
    seed: int = 0  # seed of the env, the network, the replay and exploration
    lr: float = 1e-3  # Adam learning rate
    gamma: float = 0.99  # discount
    batch_size: int = 64  # transitions per gradient step
    learning_starts: int = 500  # env steps before the first update
    target_period: int = 200  # gradient steps between target-network copies
    eps_steps: int = 5_000  # env steps of the linear epsilon decay from 1.0 to 0.02


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__)
    for name, default in vars(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    return Args(**vars(parser.parse_args()))


args = parse_args()
torch.set_num_threads(1)  # small networks run fastest on one thread
torch.set_flush_denormal(True)  # Adam state of tiny gradients goes denormal: slow on a CPU
rng = np.random.default_rng(args.seed)
torch.manual_seed(args.seed)
env = gym.make("CartPole-v1")
q_net = build_q_network(env.observation_space, env.action_space.n, hidden_sizes=(256, 256))
target_net = build_q_network(env.observation_space, env.action_space.n, hidden_sizes=(256, 256))
target_net.load_state_dict(q_net.state_dict())
optimizer = torch.optim.Adam(q_net.parameters(), lr=args.lr)
replay = ReplayBuffer(50_000, env.observation_space.shape, np.float32,
                      sampler=UniformSampler(seed=args.seed))  # fmt: skip
inlet = NStepInlet(replay, gamma=args.gamma)  # raw env steps -> (1-step) transitions
epsilon = Linear(1.0, 0.02, args.eps_steps)
update_target = HardUpdate(args.target_period)

obs, _ = env.reset(seed=args.seed)
episode_return, returns, updates = 0.0, [], 0
for step in range(args.steps):
    with torch.no_grad():
        q_values = q_net(torch.as_tensor(obs[None]))
    action = int(epsilon_greedy(q_values, epsilon(step), rng)[0])
    next_obs, reward, terminated, truncated, _ = env.step(action)
    inlet.add(obs[None], np.array([action]), np.array([reward]), next_obs[None],
              np.array([terminated]), np.array([truncated]))  # fmt: skip
    episode_return += reward
    obs = next_obs
    if terminated or truncated:
        returns.append(episode_return)
        episode_return = 0.0
        obs, _ = env.reset()

    if step >= args.learning_starts:
        batch = replay.sample(args.batch_size)
        with torch.no_grad():
            q_next = target_net(torch.as_tensor(batch.next_obs))
            target = dqn_target(
                torch.as_tensor(batch.reward), torch.as_tensor(batch.discount), q_next
            )
        q_taken = q_net(torch.as_tensor(batch.obs)).gather(
            1, torch.as_tensor(batch.action)[:, None]
        )
        loss, _ = huber_loss(q_taken.squeeze(1), target)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        updates += 1
        update_target(updates, target_net, q_net)

    if (step + 1) % 5_000 == 0:
        print(f"step {step + 1}: mean return of the last 10 episodes {np.mean(returns[-10:]):.1f}")

scores = evaluate(
    lambda o: greedy(q_net(torch.as_tensor(o)).detach()), gym.make("CartPole-v1"), 10, seed=1
)
print(f"greedy evaluation over 10 episodes: {np.mean(scores):.1f}")
