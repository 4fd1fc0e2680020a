"""Bytes of replay per stored transition for 84x84x4 stacked frames: dqnlib vs SB3.

Frames are random (no two alike, the worst case for sharing), stacked by gymnasium's
`FrameStackObservation` over episodes of random length, and added one vector step at a time
until every buffer has wrapped around. Memory is what the buffer holds once full: for
`FrameStorage` the pool slots in use plus its per-transition arrays (`nbytes()`), for the
array buffers the nbytes of their arrays. SB3 is measured when importable (run this with
/work/venv-bench/bin/python); otherwise its rows say why they are missing.

    /work/venv-bench/bin/python -m benchmarks.pixel_memory [--capacity 5000] [--n-step 3]
"""

from __future__ import annotations

import argparse
import csv
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import FrameStackObservation

from dqnlib.replay import ArrayStorage, NStepInlet, ReplayBuffer
from dqnlib.replay.frame_storage import FrameStorage

FRAME = (84, 84)
STACK = 4
FRAME_BYTES = FRAME[0] * FRAME[1]
RESULTS = Path(__file__).parent / "results"


class NoiseFrames(gym.Env):
    """Random uint8 84x84 frames; episodes of 50..800 steps."""

    observation_space = gym.spaces.Box(0, 255, FRAME, np.uint8)
    action_space = gym.spaces.Discrete(4)

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.t = self.length = 0

    def _frame(self) -> np.ndarray:
        return self.rng.integers(0, 256, FRAME, dtype=np.uint8)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.t, self.length = 0, int(self.rng.integers(50, 801))
        return self._frame(), {}

    def step(self, action: int):
        self.t += 1
        return self._frame(), 0.0, self.t >= self.length, False, {}


def steps(count: int, seed: int = 0) -> Iterator[tuple[np.ndarray, ...]]:
    """(obs, action, reward, next_obs, terminated, truncated) for one env, batch dim 1."""
    env = FrameStackObservation(NoiseFrames(seed), STACK)
    obs, _ = env.reset()
    for t in range(count):
        next_obs, reward, terminated, truncated, _ = env.step(t % 4)
        yield (obs[None], np.array([t % 4]), np.array([reward]), next_obs[None],
               np.array([terminated]), np.array([truncated]))  # fmt: skip
        obs = env.reset()[0] if terminated or truncated else next_obs


def ours(capacity: int, n_step: int, frames: bool) -> tuple[Callable, Callable, Callable]:
    shape = (STACK, *FRAME)
    storage = FrameStorage(capacity, shape) if frames else ArrayStorage(capacity, shape, np.uint8)
    buffer = ReplayBuffer(capacity, shape, np.uint8, storage=storage, seed=0)
    inlet = NStepInlet(buffer, n_step=n_step)

    def nbytes() -> int:
        if frames:
            return storage.nbytes()
        state = storage.state_dict()  # once full: copies of the whole arrays
        return sum(v.nbytes for v in state.values() if isinstance(v, np.ndarray))

    return inlet.add, lambda: buffer.sample(32), nbytes


def sb3(capacity: int, optimize: bool) -> tuple[Callable, Callable, Callable]:
    from stable_baselines3.common.buffers import ReplayBuffer as SB3Buffer

    space = gym.spaces.Box(0, 255, (STACK, *FRAME), np.uint8)
    buffer = SB3Buffer(
        capacity, space, gym.spaces.Discrete(4), device="cpu",
        optimize_memory_usage=optimize, handle_timeout_termination=not optimize,
    )  # fmt: skip

    def add(obs, action, reward, next_obs, terminated, truncated) -> None:
        buffer.add(obs, next_obs, action, reward, terminated | truncated, [{}])

    def nbytes() -> int:
        return sum(v.nbytes for v in vars(buffer).values() if isinstance(v, np.ndarray))

    return add, lambda: buffer.sample(32), nbytes


def measure(name: str, make: Callable, capacity: int) -> dict[str, object]:
    """Fill 1.5 x capacity (wrapping around), then bytes per transition and sample time."""
    try:
        add, sample, nbytes = make()
    except ImportError as error:
        return {"buffer": name, "note": f"not measured: {error}"}
    for step in steps(capacity + capacity // 2):
        add(*step)
    per = nbytes() / capacity
    sample()
    start = time.perf_counter()
    for _ in range(50):
        sample()
    return {
        "buffer": name,
        "bytes_per_transition": round(per),
        "frames_per_transition": round(per / FRAME_BYTES, 3),
        "gb_per_1m": round(per * 1e6 / 1e9, 2),
        "sample32_ms": round((time.perf_counter() - start) / 50 * 1e3, 3),
        "note": "",
    }


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--capacity", type=int, default=5_000, help="transitions per buffer")
    parser.add_argument("--n-step", type=int, default=3, help="dqnlib's n-step return")
    parser.add_argument("--out", type=Path, default=RESULTS / "pixel_memory.csv")
    args = parser.parse_args(argv)
    c = args.capacity
    rows = [
        measure("dqnlib FrameStorage", lambda: ours(c, args.n_step, True), c),
        measure("dqnlib ArrayStorage", lambda: ours(c, args.n_step, False), c),
        measure("SB3 ReplayBuffer", lambda: sb3(c, False), c),
        measure("SB3 ReplayBuffer optimize_memory_usage", lambda: sb3(c, True), c),
    ]
    columns = ["buffer", "bytes_per_transition", "frames_per_transition", "gb_per_1m",
               "sample32_ms", "note"]  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("w", newline="") as f:
        writer = csv.DictWriter(f, columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    print(f"84x84x{STACK} uint8 stacks, capacity {c}, one frame = {FRAME_BYTES} B\n")
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    for row in rows:
        print("| " + " | ".join(str(row.get(k, "")) for k in columns) + " |")
    print(f"\nwrote {args.out}")
    return rows


if __name__ == "__main__":
    main()
