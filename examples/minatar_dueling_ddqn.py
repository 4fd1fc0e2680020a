"""Dueling Double DQN on MinAtar SpaceInvaders with the thesis' death partition, top to bottom.

Every batch holds `death_share` transitions where the agent died (kept in their own small
memory), the rest from the main memory. The reward is the thesis' +1 (score rose) / -1 (died);
the game's own score is printed. Needs the minatar extra.

python examples/minatar_dueling_ddqn.py --steps 100000
"""

import argparse
from dataclasses import dataclass

import numpy as np
import torch

from dqnlib.evaluation import evaluate
from dqnlib.exploration import epsilon_greedy, greedy
from dqnlib.math.losses import huber_loss
from dqnlib.math.targets import double_dqn_target
from dqnlib.networks import build_q_network
from dqnlib.replay import NStepInlet, Partition, PartitionedReplay, ReplayBuffer, route_flag
from dqnlib.schedules import Linear
from dqnlib.target_update import HardUpdate
from dqnlib.wrappers import make_minatar_env


@dataclass
class Args:
    env_id: str = "MinAtar/SpaceInvaders-v1"  # a MinAtar game
    steps: int = 100_000  # env steps to train for
    seed: int = 0  # seed of the env, the network, the replay and exploration
    lr: float = 1e-3  # Adam learning rate
    gamma: float = 0.99  # discount
    batch_size: int = 32  # transitions per gradient step
    death_share: int = 4  # of them, transitions where the agent died
    n_step: int = 3  # n of the n-step return
    learning_starts: int = 1_000  # env steps before the first update
    train_every: int = 2  # env steps per gradient step
    target_period: int = 250  # gradient steps between target-network copies
    eps_steps: int = 10_000  # env steps of the linear epsilon decay from 1.0 to 0.05


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__)
    for name, default in vars(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    return Args(**vars(parser.parse_args()))


args = parse_args()
torch.set_num_threads(1)  # small networks: one thread is fastest
torch.set_flush_denormal(True)  # Adam state of tiny gradients goes denormal: slow on a CPU
rng = np.random.default_rng(args.seed)
torch.manual_seed(args.seed)
env = make_minatar_env(args.env_id)  # 10x10xC bool frames, info["life_lost"], +1/-1 reward
n_actions = int(env.action_space.n)
q_net = build_q_network(env.observation_space, n_actions, dueling=True, torso="small")
target_net = build_q_network(env.observation_space, n_actions, dueling=True, torso="small")
target_net.load_state_dict(q_net.state_dict())
optimizer = torch.optim.Adam(q_net.parameters(), lr=args.lr)
main = ReplayBuffer(100_000, env.observation_space.shape, np.bool_, seed=args.seed)
deaths = Partition("death", 10_000, args.death_share, route=route_flag("life_lost"))
replay = PartitionedReplay(main, [deaths], seed=args.seed)
inlet = NStepInlet(replay, n_step=args.n_step, gamma=args.gamma)
epsilon = Linear(1.0, 0.05, args.eps_steps)
update_target = HardUpdate(args.target_period)

obs, _ = env.reset(seed=args.seed)
score, scores, updates = 0.0, [], 0
for step in range(args.steps):
    with torch.no_grad():
        q_values = q_net(torch.as_tensor(obs[None]))
    action = int(epsilon_greedy(q_values, epsilon(step), rng)[0])
    next_obs, reward, terminated, truncated, info = env.step(action)
    inlet.add(obs[None], np.array([action]), np.array([reward]), next_obs[None],
              np.array([terminated]), np.array([truncated]),
              flags={"life_lost": np.array([info["life_lost"]])})  # fmt: skip
    score += info["raw_reward"]
    obs = next_obs
    if terminated or truncated:
        scores.append(score)
        score = 0.0
        obs, _ = env.reset()

    if step >= args.learning_starts and step % args.train_every == 0:
        batch = replay.sample(args.batch_size)
        obs_b, next_b = torch.as_tensor(batch.obs), torch.as_tensor(batch.next_obs)
        with torch.no_grad():  # Double DQN: the online net picks, the target net evaluates
            target = double_dqn_target(torch.as_tensor(batch.reward),
                                       torch.as_tensor(batch.discount),
                                       target_net(next_b), q_net(next_b))  # fmt: skip
        q_taken = q_net(obs_b).gather(1, torch.as_tensor(batch.action)[:, None]).squeeze(1)
        loss, _ = huber_loss(q_taken, target)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(q_net.parameters(), 10.0)
        optimizer.step()
        updates += 1
        update_target(updates, target_net, q_net)

    if (step + 1) % 10_000 == 0:
        print(f"step {step + 1}: mean score of the last 20 episodes {np.mean(scores[-20:]):.1f}"
              f" (memory: {replay.fill_levels()})")  # fmt: skip

eval_env = make_minatar_env(args.env_id, thesis_reward=False)  # the game's own score
greedy_scores = evaluate(lambda o: greedy(q_net(torch.as_tensor(o)).detach()), eval_env, 10, 1)
print(f"greedy score over 10 episodes: {np.mean(greedy_scores):.1f}")
