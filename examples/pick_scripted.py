"""Run the scripted picker in the MuJoCo picking environment and optionally save a GIF.

    python examples/pick_scripted.py --episodes 3 --gif docs/pick_scripted.gif

Needs the ``mujoco`` extra (``pip install dqnlib[mujoco]``); on a headless machine set
``MUJOCO_GL=egl`` (or ``osmesa``) to record frames.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from dqnlib.envs.pick import START_MODES, ObjectSpec, PickEnv, ScriptedPicker
from dqnlib.envs.pick.objects import SHAPES


@dataclass
class Args:
    """Command-line options."""

    episodes: int = 3  # episodes per start mode
    seed: int = 0  # seed of the first episode
    gif: str | None = None  # save the first episode of each start mode here (.gif or .mp4)
    shape: str = "cube"  # the object: one of dqnlib.envs.pick.objects.SHAPES


def parse_args() -> Args:
    parser = argparse.ArgumentParser(description="Scripted picking in dqnlib's MuJoCo arm.")
    parser.add_argument("--episodes", type=int, default=Args.episodes)
    parser.add_argument("--seed", type=int, default=Args.seed)
    parser.add_argument("--gif", default=None, help="path of a GIF/MP4 to write")
    parser.add_argument("--shape", default=Args.shape, choices=SHAPES)
    return Args(**vars(parser.parse_args()))


def main() -> None:
    args = parse_args()
    env = PickEnv(
        render_mode="rgb_array" if args.gif else None, objects=ObjectSpec(shapes=(args.shape,))
    )
    policy = ScriptedPicker.for_env(env)
    frames = []
    for mode in START_MODES:
        wins = 0
        for episode in range(args.episodes):
            record = args.gif is not None and episode == 0
            obs, _ = env.reset(seed=args.seed + episode, options={"start_mode": mode})
            episode_return, done = 0.0, False
            while not done:
                if record:
                    frames.append(env.render())
                obs, reward, terminated, truncated, info = env.step(policy(obs))
                episode_return += reward
                done = terminated or truncated
            wins += info["is_success"]
            print(
                f"{mode:9s} episode {episode}: return {episode_return:8.1f} "
                f"success {info['is_success']}"
            )
        print(f"{mode:9s} success {wins}/{args.episodes}")
    if args.gif:
        from dqnlib.visual.video import save_episode_video

        print("wrote", save_episode_video(frames, args.gif, fps=env.metadata["render_fps"]))
    env.close()


if __name__ == "__main__":
    main()
