"""Update throughput on one device (a GPU when lent): the CartPole MLP and the Nature CNN.

    python -m benchmarks.device_update --device cuda [--updates 500] [--rounds 5]
    python -m benchmarks.device_update --device cpu --threads 1   # the same on the CPU

Two comparisons, each dqnlib ``DQNAgent.update()`` vs SB3 ``DQN.train()`` vs the plain-torch
floor (a ready batch already on the device: forward, target forward, Huber, backward, clip,
Adam), interleaved in rounds as every other benchmark:
- ``device_update_mlp``: the 4-256-256-2 MLP, batch 64 (the CPU `update_throughput` setup);
- ``device_update_cnn``: the Nature CNN on batch 32 of 4x84x84 uint8 frames, 6 actions.
dqnlib and SB3 sample from a CPU replay and move the batch to the device each update, as
their users' training does. Vanilla DQN targets and a gradient clip at 10 everywhere. GPU
timings wait for the device (`torch.cuda.synchronize`) before the clock stops. The card's name
goes into the machine record. Results: benchmarks/results/device_update-DEVICE*.
"""

from __future__ import annotations

import argparse
import copy
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from benchmarks.harness import Comparison, Contender, Measurement, Trial, require, run_comparison
from benchmarks.harness import timed_rate as _rate
from benchmarks.replay_data import Transitions, make_transitions
from benchmarks.update_throughput import MAX_GRAD_NORM, _mlp, floor_step

LEARNING_RATE = 2.5e-4
FRAMES = (4, 84, 84)
FILL = {"mlp": 10_000, "cnn": 2_000}  # transitions in each replay before timing
BATCH = {"mlp": 64, "cnn": 32}
ACTIONS = {"mlp": 2, "cnn": 6}


def make_frames(n: int, seed: int = 0) -> Transitions:
    """Random uint8 stacked frames [n, 4, 84, 84] with 6 actions; one in 200 terminal."""
    rng = np.random.default_rng(seed)
    obs = rng.integers(0, 256, size=(n + 1, *FRAMES), dtype=np.uint8)
    return Transitions(
        obs=obs[:-1],
        action=rng.integers(0, ACTIONS["cnn"], size=n, dtype=np.int64),
        reward=rng.choice(np.array([-1.0, 0.0, 1.0], dtype=np.float32), size=n),
        next_obs=obs[1:],
        terminated=rng.random(n) < 1 / 200,
        truncated=np.zeros(n, dtype=bool),
    )


def _data(kind: str) -> Transitions:
    return make_transitions(FILL[kind]) if kind == "mlp" else make_frames(FILL[kind])


def _space(kind: str):
    """The observation space: CartPole's 4 floats, or 4x84x84 uint8 frames."""
    import gymnasium as gym

    if kind == "mlp":
        return gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
    return gym.spaces.Box(0, 255, FRAMES, np.uint8)


def _floor_network(kind: str):
    """The plain-torch network: the CartPole MLP, or the Nature CNN with its /255 scaling."""
    import torch
    from torch import nn

    if kind == "mlp":
        return _mlp()

    class Scale(nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x.float() / 255.0

    torch.manual_seed(0)
    return nn.Sequential(
        Scale(),
        nn.Conv2d(4, 32, 8, stride=4), nn.ReLU(),
        nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
        nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(),
        nn.Flatten(), nn.Linear(3136, 512), nn.ReLU(), nn.Linear(512, ACTIONS["cnn"]),
    )  # fmt: skip


def _timed(updates: int, run: Callable[[], None], device: str) -> Measurement:
    """Rate of `run`, which performs `updates` updates, waiting for a CUDA device to finish."""
    import torch

    def body() -> None:
        run()
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    return Measurement({"updates_per_s": _rate(updates, body)})


def _repeat(step: Callable[[], None], times: int) -> Callable[[], None]:
    def run() -> None:
        for _ in range(times):
            step()

    return run


def floor(kind: str, device: str, updates: int) -> Callable[[], Trial]:
    """The same computation on a batch already on the device, fused Adam."""

    def setup() -> Trial:
        import torch

        online = _floor_network(kind).to(device)
        target = copy.deepcopy(online).requires_grad_(False)
        optimizer = torch.optim.Adam(online.parameters(), lr=LEARNING_RATE, fused=True)
        data, n = _data(kind), BATCH[kind]
        obs = torch.as_tensor(data.obs[:n], device=device)
        next_obs = torch.as_tensor(data.next_obs[:n], device=device)
        action = torch.as_tensor(data.action[:n], device=device).unsqueeze(1)
        reward = torch.as_tensor(data.reward[:n], device=device)
        discount = torch.as_tensor(
            0.99 * (1 - data.terminated[:n].astype(np.float32)), device=device
        )

        step = floor_step(online, target, optimizer, (obs, action, reward, discount, next_obs))
        return lambda _: _timed(updates, _repeat(step, updates), device)

    return setup


def sb3(kind: str, device: str, updates: int) -> Callable[[], Trial]:
    """SB3 ``DQN.train(updates, batch)``: MlpPolicy [256, 256] or CnnPolicy (Nature CNN)."""

    def setup() -> Trial:
        require("stable_baselines3")
        import gymnasium as gym
        from stable_baselines3 import DQN
        from stable_baselines3.common.logger import configure

        data = _data(kind)

        class Spaces(gym.Env):  # SB3 reads only the spaces; train() never steps it
            observation_space = _space(kind)
            action_space = gym.spaces.Discrete(ACTIONS[kind])

        policy = ("MlpPolicy", {"net_arch": [256, 256]}) if kind == "mlp" else ("CnnPolicy", {})
        model = DQN(
            policy[0], Spaces(), learning_rate=LEARNING_RATE, batch_size=BATCH[kind],
            buffer_size=FILL[kind], learning_starts=0, policy_kwargs=policy[1], seed=0,
            device=device, max_grad_norm=MAX_GRAD_NORM,
        )  # fmt: skip
        model.set_logger(configure(None, [""]))
        done = data.terminated.astype(np.float32)
        for i in range(len(data)):
            model.replay_buffer.add(
                data.obs[i : i + 1], data.next_obs[i : i + 1], data.action[i : i + 1, None],
                data.reward[i : i + 1], done[i : i + 1], [{}],
            )  # fmt: skip
        return lambda _: _timed(updates, lambda: model.train(updates, BATCH[kind]), device)

    return setup


def dqnlib(kind: str, device: str, updates: int) -> Callable[[], Trial]:
    """dqnlib ``DQNAgent.update()`` sampling from a uniform CPU replay, DQN target, Huber."""

    def setup() -> Trial:
        require("dqnlib.agents")
        import torch

        from benchmarks.replay_ours import fill_bulk
        from dqnlib.agents import DQNAgent
        from dqnlib.math.targets import DQNTarget
        from dqnlib.networks import build_q_network
        from dqnlib.replay import ReplayBuffer, UniformSampler
        from dqnlib.target_update import HardUpdate

        torch.manual_seed(0)
        data = _data(kind)
        space = _space(kind)
        if kind == "mlp":
            network = build_q_network(space, ACTIONS[kind], hidden_sizes=(256, 256))
        else:
            network = build_q_network(space, ACTIONS[kind], torso="nature")
        replay = ReplayBuffer(FILL[kind], space.shape, space.dtype, sampler=UniformSampler(seed=0))
        fill_bulk(replay, data)
        agent = DQNAgent(
            network, ACTIONS[kind], replay,
            optimizer=torch.optim.Adam(network.parameters(), lr=LEARNING_RATE, fused=True),
            target_rule=DQNTarget(), target_updater=HardUpdate(1_000),
            batch_size=BATCH[kind], grad_clip_norm=MAX_GRAD_NORM, device=device,
        )  # fmt: skip
        return lambda _: _timed(updates, _repeat(agent.update, updates), device)

    return setup


def comparisons(device: str, updates: int) -> list[Comparison]:
    """The MLP and CNN update comparisons on `device`."""
    described = {
        "mlp": "CartPole 4-256-256-2 MLP, batch 64",
        "cnn": "Nature CNN, batch 32 of 4x84x84 uint8 frames, 6 actions",
    }
    return [
        Comparison(
            f"device_update_{kind}",
            f"Gradient steps/s on {device}: {text}. dqnlib and SB3 sample from their CPU "
            "replay and move the batch each update; the floor starts from a batch on the device.",
            {"updates_per_s": "gradient steps/s"},
            [
                Contender("dqnlib", dqnlib(kind, device, updates)),
                Contender("sb3", sb3(kind, device, updates)),
                Contender("torch-floor", floor(kind, device, updates)),
            ],
            reference="dqnlib",
        )
        for kind, text in described.items()
    ]


def main(argv: Sequence[str] | None = None) -> int:
    """Run both comparisons on one device and write the results."""
    import torch

    from benchmarks.machine import machine_record
    from benchmarks.report import write_all

    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.device_update",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--updates", type=int, default=500, help="updates per timed trial")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = parser.parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        parser.error(f"--device {args.device}: torch sees no CUDA device here")
    if args.updates < 1 or args.rounds < 1:
        parser.error("--updates and --rounds must be >= 1")
    machine = machine_record()
    if args.device.startswith("cuda"):
        machine["device"] = torch.cuda.get_device_name(torch.device(args.device))
    else:
        machine["device"] = "cpu"
    results = [
        run_comparison(c, rounds=args.rounds) for c in comparisons(args.device, args.updates)
    ]
    for path in write_all(
        results, machine, args.out, f"device_update-{args.device.replace(':', '')}"
    ):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
