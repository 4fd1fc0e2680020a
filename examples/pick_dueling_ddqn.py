"""Dueling Double DQN picks a box with the MuJoCo arm, one memory partition per start mode.

    python examples/pick_dueling_ddqn.py --steps 200000 --export pick_q.pt --gif pick.gif

The thesis' setup (section V) on the vector observation of ``dqnlib/Pick-v1``: every episode
starts far (home pose), 10 cm above the object, or with the object between the open fingers;
far transitions go to the main memory, the two others each to their own partition, and every
batch takes a third from each, so the easy starts are learned while the far one is explored.
The same run from a preset: ``dqnlib train dqnlib/Pick-v1 --preset dueling-ddqn-startmodes``.
Needs the ``mujoco`` extra.
"""

import argparse
import time
from dataclasses import dataclass

import numpy as np
import torch

from dqnlib.envs.pick import START_MODES, PickEnv, PickTask, TaskSpec
from dqnlib.exploration import epsilon_greedy, greedy
from dqnlib.math.losses import huber_loss
from dqnlib.math.targets import double_dqn_target
from dqnlib.networks import build_q_network
from dqnlib.replay import NStepInlet, Partition, PartitionedReplay, ReplayBuffer, UniformSampler
from dqnlib.schedules import Linear
from dqnlib.target_update import HardUpdate


@dataclass
class Args:
    steps: int = 200_000  # env steps to train for
    seed: int = 0  # seed of the env, the network, the replay and exploration
    lr: float = 5e-4  # Adam learning rate
    gamma: float = 0.99  # discount
    n_step: int = 3  # n of the n-step return
    reward_scale: float = 0.01  # multiplies every reward term: the +1000 bonus becomes +10
    hidden: int = 128  # width of the two hidden layers
    batch_size: int = 64  # transitions per gradient step, a third from each start mode
    capacity: int = 100_000  # transitions per start mode's memory
    learning_starts: int = 2_000  # env steps before the first update
    train_every: int = 4  # env steps between gradient steps
    target_period: int = 1_000  # gradient steps between target-network copies
    eps_steps: int = 50_000  # env steps of the linear epsilon decay from 1.0 ...
    eps_end: float = 0.05  # ... to this floor
    eval_episodes: int = 20  # greedy episodes per start mode at the end
    export: str = ""  # write the trained Q-network here as TorchScript (.pt) if given
    gif: str = ""  # save a greedy episode from each start mode here (.gif) if given


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in vars(Args()).items():
        parser.add_argument(f"--{name.replace('_', '-')}", type=type(default), default=default)
    return Args(**vars(parser.parse_args()))


args = parse_args()
torch.set_num_threads(1)  # fastest for a small network on a CPU
torch.set_flush_denormal(True)  # Adam state of tiny gradients goes denormal: slow on a CPU
torch.manual_seed(args.seed)
rng = np.random.default_rng(args.seed)
env = PickEnv(task=PickTask(TaskSpec(reward_scale=args.reward_scale)))
space, n_actions = env.observation_space, int(env.action_space.n)
q_net = build_q_network(space, n_actions, hidden_sizes=(args.hidden,) * 2, dueling=True)
target_net = build_q_network(space, n_actions, hidden_sizes=(args.hidden,) * 2, dueling=True)
target_net.load_state_dict(q_net.state_dict())
optimizer = torch.optim.Adam(q_net.parameters(), lr=args.lr)
main = ReplayBuffer(args.capacity, space.shape, np.float32, sampler=UniformSampler(seed=args.seed))
replay = PartitionedReplay(main, [
    Partition("above", args.capacity, 1 / 3, key="above"),
    Partition("in_grasp", args.capacity, 1 / 3, key="in_grasp"),
], main_key="far")  # fmt: skip
inlet = NStepInlet(replay, n_step=args.n_step, gamma=args.gamma)  # routed by each step's key
epsilon = Linear(1.0, args.eps_end, args.eps_steps)
update_target = HardUpdate(args.target_period)

obs, info = env.reset(seed=args.seed)
mode, updates, start = info["start_mode"], 0, time.perf_counter()
recent = {m: [] for m in START_MODES}  # training successes per start mode
for step in range(args.steps):
    with torch.no_grad():
        q_values = q_net(torch.as_tensor(obs[None]))
    action = int(epsilon_greedy(q_values, epsilon(step), rng)[0])
    next_obs, reward, terminated, truncated, info = env.step(action)
    inlet.add(obs[None], np.array([action]), np.array([reward]), next_obs[None],
              np.array([terminated]), np.array([truncated]), key=np.array([mode]))  # fmt: skip
    obs = next_obs
    if terminated or truncated:
        recent[mode] = [*recent[mode][-19:], info["is_success"]]
        obs, info = env.reset()
        mode = info["start_mode"]

    if step >= args.learning_starts and step % args.train_every == 0:
        batch = replay.sample(args.batch_size)
        next_t = torch.as_tensor(batch.next_obs)
        with torch.no_grad():
            target = double_dqn_target(torch.as_tensor(batch.reward),
                                       torch.as_tensor(batch.discount),
                                       target_net(next_t), q_net(next_t))  # fmt: skip
        q_taken = q_net(torch.as_tensor(batch.obs)).gather(
            1, torch.as_tensor(batch.action)[:, None]
        )
        loss, _ = huber_loss(q_taken.squeeze(1), target)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(q_net.parameters(), 10.0)
        optimizer.step()
        updates += 1
        update_target(updates, target_net, q_net)

    if (step + 1) % 10_000 == 0:
        rates = ", ".join(f"{m} {np.mean(v or [0]):.0%}" for m, v in recent.items())
        print(f"step {step + 1} ({time.perf_counter() - start:.0f} s): "
              f"training success over the last 20 episodes: {rates}", flush=True)  # fmt: skip


def policy(observation: np.ndarray) -> int:
    with torch.no_grad():
        return int(greedy(q_net(torch.as_tensor(observation[None])))[0])


eval_env = PickEnv(render_mode="rgb_array" if args.gif else None)
frames = []
for i, mode in enumerate(START_MODES):
    wins = 0
    for episode in range(args.eval_episodes):
        obs, _ = eval_env.reset(seed=10_000 * (i + 1) + episode, options={"start_mode": mode})
        done = False
        while not done:
            if args.gif and episode == 0:
                frames.append(eval_env.render()[::2, ::2])  # half size keeps the GIF small
            obs, _, terminated, truncated, info = eval_env.step(policy(obs))
            done = terminated or truncated
        wins += info["is_success"]
    print(f"greedy success from {mode}: {wins}/{args.eval_episodes}")
if args.gif:
    from dqnlib.visual.video import save_episode_video

    print("wrote", save_episode_video(frames, args.gif, fps=eval_env.metadata["render_fps"]))
if args.export:
    from dqnlib.export import export_torchscript

    example = np.stack([eval_env.reset(seed=s)[0] for s in range(16)])
    print("wrote", export_torchscript(q_net, example, args.export, metadata={"env": "Pick-v1"}))
