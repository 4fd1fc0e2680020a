"""Train briefly; load the saved model, evaluate it, record an episode, export it, and check
that every copy acts alike."""

import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from dqnlib.cli import main
from dqnlib.evaluation import evaluate, greedy_policy
from dqnlib.export import (
    export_onnx,
    export_torchscript,
    load_torchscript,
    onnx_available,
    run_onnx,
)
from dqnlib.model_io import load_model
from dqnlib.visual.video import save_episode_video

with tempfile.TemporaryDirectory() as tmp:
    run_dir = Path(tmp) / "cartpole"
    # 1. A short run writes run_dir/model.pt (the greedy network and the config it ran with).
    argv = ["train", "CartPole-v1", "--preset", "dueling-ddqn", "--steps", "3000"]
    assert main([*argv, "--run-dir", str(run_dir), "--no-progress"]) == 0

    # 2. Load it: weights_only loading, nothing in the file runs; the network is rebuilt from
    #    the config recorded beside the weights.
    network, config = load_model(run_dir / "model.pt")
    print("loaded a", type(network.head).__name__, "trained with lr", config.agent.lr)

    # 3. Evaluate the greedy policy on seeded episodes (what `dqnlib eval RUN_DIR` runs).
    env = gym.make("CartPole-v1")
    returns = evaluate(greedy_policy(network), env, episodes=5, seed=100)
    print("greedy returns", returns)

    # 4. Record one greedy episode as a GIF (MP4 with imageio-ffmpeg): frames from rgb_array.
    render_env = gym.make("CartPole-v1", render_mode="rgb_array", max_episode_steps=60)
    policy, frames = greedy_policy(network), []
    obs, _ = render_env.reset(seed=0)
    done = False
    while not done:
        frames.append(render_env.render())
        obs, _, terminated, truncated, _ = render_env.step(int(policy(obs[None])[0]))
        done = terminated or truncated
    gif = save_episode_video(frames, Path(tmp) / "episode.gif", fps=30)
    print("recorded", len(frames), "frames to", gif.name)

    # 5. Export: TorchScript for torch (Python or C++) without dqnlib, ONNX for any runtime.
    obs = np.stack([env.observation_space.sample() for _ in range(8)])
    scripted = export_torchscript(network, obs, Path(tmp) / "q.pt", metadata={"env": "CartPole-v1"})
    module, meta = load_torchscript(scripted)  # only for files you wrote: TorchScript is code
    with torch.no_grad():
        expected = network(torch.from_numpy(obs)).numpy()
        np.testing.assert_allclose(module(torch.from_numpy(obs)).numpy(), expected, rtol=1e-5)
    print("TorchScript metadata:", meta)
    if onnx_available():
        path = export_onnx(network, obs, Path(tmp) / "q.onnx")
        np.testing.assert_allclose(run_onnx(path, obs), expected, rtol=1e-4, atol=1e-5)
        print("ONNX file gives the same Q-values:", path.name)
