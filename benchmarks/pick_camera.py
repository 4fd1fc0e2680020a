"""What a picking camera sees: the object's visible pixels per start mode and a lift's change.

For a camera of the picking env (the deployable observation's fixed ``cell`` camera by
default, or the ``wrist`` one), over fresh starts per start mode, at the observation's size:

- the object's visible pixels (MuJoCo's segmentation render: what the arm and fingers do not
  hide), the share of starts in which it is in view at all, and the share in which it touches
  the image's edge (cut off);
- a lift: the scripted picker picks from the in-grasp start; the image when the pads have
  closed on the object against the image once it is 5 cm higher: the mean absolute change
  (of 255) and the share of pixels changed by more than 32;
- the frames figure: the camera's observation at each start mode and after the lift
  (``pick_camera_<camera>.png``, each 84x84 frame shown at 3x).

    MUJOCO_GL=egl python -m benchmarks.pick_camera [--camera cell] [--episodes 50]
        [--randomisation standard]

Writes ``benchmarks/results/pick_camera_<camera>[_<randomisation>].json`` (and the png).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
LIFT = 0.05


def _object_pixels(env, renderer, camera: str) -> np.ndarray:
    """A boolean (H, W) mask of the pixels showing the object."""
    renderer.update_scene(env.data, camera=camera)
    segment = renderer.render()
    from dqnlib.envs.pick.env import mujoco

    geom = env.model.geom("object").id
    return (segment[..., 0] == geom) & (segment[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))


def visibility(env, camera: str, episodes: int) -> dict[str, float]:
    """Visible object pixels per start mode over ``episodes`` fresh starts each."""
    from dqnlib.envs.pick import START_MODES
    from dqnlib.envs.pick.camera import make_renderer

    h, w = env.image_spec.height, env.image_spec.width
    renderer = make_renderer(env.model, h, w)
    renderer.enable_segmentation_rendering()
    out: dict[str, float] = {"pixels": h * w}
    for mode in START_MODES:
        counts, edge = [], 0
        for episode in range(episodes):
            env.reset(seed=10_000 + episode, options={"start_mode": mode})
            mask = _object_pixels(env, renderer, camera)
            counts.append(int(mask.sum()))
            border = mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any()
            edge += bool(border)
        counts_ = np.array(counts)
        out[f"{mode}_in_view"] = float((counts_ > 0).mean())
        out[f"{mode}_pixels_min"] = float(counts_.min())
        out[f"{mode}_pixels_median"] = float(np.median(counts_))
        out[f"{mode}_at_edge"] = edge / episodes
    renderer.close()
    return out


def lift(env, episodes: int) -> tuple[dict[str, float], list[np.ndarray]]:
    """The image change between the closed grasp and a 5 cm lift (scripted in-grasp picks),
    and the first episode's two frames."""
    from dqnlib.envs.pick import OBS_SIZE, ScriptedPicker

    picker = ScriptedPicker.for_env(env)
    changes, shares, frames = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=20_000 + episode, options={"start_mode": "in_grasp"})
        grasped = None
        for _ in range(env.max_episode_steps):
            action = picker(env._vector()[:OBS_SIZE])  # the picker reads the object's state
            state = env.last_state
            if grasped is None and state.left_contact and state.right_contact:
                grasped = obs["image"].astype(np.int16)
            obs, _, terminated, truncated, _ = env.step(action)
            if grasped is not None and env.last_state.object_height >= LIFT:
                diff = np.abs(obs["image"].astype(np.int16) - grasped)
                changes.append(float(diff.mean()))
                shares.append(float((diff.max(axis=2) > 32).mean()))
                if not frames:
                    frames = [grasped.astype(np.uint8), obs["image"].copy()]
                break
            if terminated or truncated:
                break
    return {
        "lift_episodes": float(len(changes)),
        "lift_change_mean": float(np.mean(changes)),
        "lift_change_min": float(np.min(changes)),
        "lift_changed_share_mean": float(np.mean(shares)),
    }, frames


def start_frames(env) -> list[np.ndarray]:
    """The observation's image at each start mode (one fresh start each)."""
    from dqnlib.envs.pick import START_MODES

    frames = []
    for mode in START_MODES:
        obs, _ = env.reset(seed=10_000, options={"start_mode": mode})
        frames.append(obs["image"].copy())
    return frames


def figure(frames: list[np.ndarray], titles: list[str], path: Path) -> None:
    """The frames side by side, each at 3x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(frames), figsize=(2.2 * len(frames), 2.5))
    for ax, frame, title in zip(axes, frames, titles, strict=True):
        ax.imshow(np.kron(frame, np.ones((3, 3, 1), np.uint8)), interpolation="nearest")
        ax.set_title(title, fontsize=16)  # 9 px or more at a page's 688 px
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Measure one camera and write its results and frames."""
    from dqnlib.envs.pick import PickEnv
    from dqnlib.envs.pick.camera import CELL_IMAGE, ImageSpec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--camera", default="cell", choices=("cell", "wrist"))
    parser.add_argument("--episodes", type=int, default=50, help="starts per mode")
    parser.add_argument("--lift-episodes", type=int, default=10)
    parser.add_argument("--randomisation", default=None, help="a level's name, e.g. standard")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.lift_episodes < 1:
        parser.error("--episodes and --lift-episodes must be >= 1")

    image = CELL_IMAGE if args.camera == "cell" else ImageSpec(cameras=("wrist",))
    env = PickEnv(observation="deployable", image=image, randomisation=args.randomisation)
    result = {"camera": args.camera, "randomisation": args.randomisation or "none"}
    result["episodes"] = args.episodes
    result.update(visibility(env, args.camera, args.episodes))
    lifted, lift_frames = lift(env, args.lift_episodes)
    result.update(lifted)
    name = f"pick_camera_{args.camera}" + (f"_{args.randomisation}" if args.randomisation else "")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{name}.json").write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    titles = ["far", "above", "in_grasp", "grasped", f"lifted {LIFT * 100:.0f} cm"]
    figure(start_frames(env) + lift_frames, titles, args.out / f"{name}.png")
    env.close()
    print(json.dumps(result, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
