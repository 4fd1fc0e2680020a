"""Run an exported (TorchScript) Q-network in the picking env, greedily, and save a GIF.

    python examples/pick_exported.py --model pick_q.pt --episodes 20 --gif docs/img/pick_trained.gif

The network is loaded with ``torch.jit.load`` alone (a Dict observation's network takes its
entries in the order its metadata lists): no dqnlib class is needed to act, which is
how a trained policy leaves the training code (e.g. for a robot's controller). Files come from
``dqnlib.export.export_torchscript``, ``examples/pick_dueling_ddqn.py --export`` or
``benchmarks/picking.py --export-dir``. Needs the ``mujoco`` extra.
"""

import argparse
import json
from dataclasses import dataclass

import torch

from dqnlib.envs.pick import START_MODES, PickEnv


@dataclass
class Args:
    model: str = "pick_q.pt"  # TorchScript file of the Q-network
    episodes: int = 20  # greedy episodes per start mode
    seed: int = 0  # seed of the first episode
    gif: str = ""  # save one episode per start mode here (its first success, else its best)
    observation: str = "vector"  # what the network was trained on: vector, image, image+proprio


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in vars(Args()).items():
        parser.add_argument(f"--{name}", type=type(default), default=default)
    return Args(**vars(parser.parse_args()))


args = parse_args()
torch.set_num_threads(1)
extra = {"dqnlib.json": ""}  # the metadata export_torchscript stores beside the weights
q_net = torch.jit.load(args.model, _extra_files=extra).eval()
entries = [
    e["name"] for e in json.loads(extra["dqnlib.json"] or "{}").get("observation_entries", [])
]
env = PickEnv(
    observation=args.observation,
    render_mode="rgb_array" if args.gif else None,
    render_size=(180, 240),
)


def inputs(obs) -> list[torch.Tensor]:
    """The network's inputs for one observation: a Dict's entries in their exported order."""
    if entries:
        return [torch.as_tensor(obs[name][None]) for name in entries]
    return [torch.as_tensor(obs[None])]


frames = []
for i, mode in enumerate(START_MODES):
    wins, shown = 0, None  # shown: (success, return, seed, frames) of the episode for the GIF
    for episode in range(args.episodes):
        seed = args.seed + 1000 * i + episode
        obs, _ = env.reset(seed=seed, options={"start_mode": mode})
        record = bool(args.gif) and not (shown and shown[0])
        episode_frames, done, ret = [], False, 0.0
        while not done:
            if record:
                episode_frames.append(env.render())
            with torch.no_grad():
                action = int(q_net(*inputs(obs)).argmax(1)[0])
            obs, reward, terminated, truncated, info = env.step(action)
            ret += reward
            done = terminated or truncated
        wins += info["is_success"]
        if record and (shown is None or info["is_success"] or ret > shown[1]):
            shown = (bool(info["is_success"]), ret, seed, episode_frames)
    print(f"greedy success from {mode}: {wins}/{args.episodes}")
    if shown is not None:
        success, ret, seed, episode_frames = shown
        if success:
            print(f"  GIF: first successful episode from {mode} (seed {seed})")
        else:
            print(
                f"  GIF: no episode from {mode} succeeded; showing its best, "
                f"seed {seed} (return {ret:.2f}), which fails"
            )
        frames += episode_frames
if args.gif and not frames:
    print("no episode was run: no GIF written")
elif args.gif:
    from dqnlib.visual.video import save_episode_video

    path = save_episode_video(frames, args.gif, fps=env.metadata["render_fps"])
    print("wrote", path)
