"""Small envs for the observation-space and action-mask tests, one per kind of space.

Each is registered under ``dqnlib-test/<Name>-v0`` when this module is imported, so the tests
(and an ``--import tests.space_envs`` run) can make them by id.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class DiscreteChain(gym.Env):
    """A chain of ``n`` states seen as ``Discrete(n)``; action 1 moves right, 0 left; reaching
    the right end pays 1 and ends the episode, every step costs 0.01. Optimum: n - 1 rights."""

    def __init__(self, n: int = 6, max_steps: int = 30) -> None:
        self.n, self.max_steps = n, max_steps
        self.observation_space = gym.spaces.Discrete(n)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self.state, self.t = 0, 0
        return self.state, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        self.t += 1
        self.state = min(max(self.state + (1 if action == 1 else -1), 0), self.n - 1)
        done = self.state == self.n - 1
        reward = 1.0 if done else -0.01
        return self.state, reward, done, self.t >= self.max_steps, {}


class DictTarget(gym.Env):
    """A ``Dict`` observation: ``position`` (float64 Box, on a line of ``size`` cells, scaled
    to [0, 1]) and ``target`` (``Discrete(size)``, drawn at reset). Actions: 0 left, 1 stay,
    2 right, with a start offset (``Discrete(3, start=-1)``: the env takes -1, 0, 1).
    Standing on the target pays 1 and ends the episode; each step costs 0.05."""

    def __init__(self, size: int = 5, max_steps: int = 20) -> None:
        self.size, self.max_steps = size, max_steps
        self.observation_space = gym.spaces.Dict(
            {
                "position": gym.spaces.Box(0.0, 1.0, (1,), dtype=np.float64),
                "target": gym.spaces.Discrete(size),
            }
        )
        self.action_space = gym.spaces.Discrete(3, start=-1)

    def _obs(self) -> dict[str, Any]:
        position = np.array([self.position / (self.size - 1)], dtype=np.float64)
        return {"position": position, "target": self.target}

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.position = int(self.np_random.integers(self.size))
        self.target = int(self.np_random.integers(self.size))
        while self.target == self.position:
            self.target = int(self.np_random.integers(self.size))
        self.t = 0
        return self._obs(), {}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        if action not in (-1, 0, 1):
            raise ValueError(f"DictTarget takes -1, 0 or 1, got {action!r}")
        self.t += 1
        self.position = min(max(self.position + int(action), 0), self.size - 1)
        done = self.position == self.target
        return self._obs(), 1.0 if done else -0.05, done, self.t >= self.max_steps, {}


class MaskedTrap(gym.Env):
    """Three actions and an ``info["action_mask"]``; observation: the step index (Box).

    Action 0 pays 0.1, action 1 pays 1.0 but is allowed only on even steps, action 2 pays 5.0
    and is never allowed: taking a disallowed action raises. An agent that ignores the mask
    would learn to want action 2 (and crash); the masked optimum alternates 1 and 0 (returns
    of 5 x 1.0 + 5 x 0.1 = 5.5 over the 10 steps). ``report_mask=False``: the same rules,
    but the env does not say which actions are allowed."""

    def __init__(self, length: int = 10, report_mask: bool = True) -> None:
        self.length, self.report_mask = length, report_mask
        self.observation_space = gym.spaces.Box(0.0, 1.0, (2,), dtype=np.float32)
        self.action_space = gym.spaces.Discrete(3)

    def _mask(self) -> np.ndarray:
        return np.array([1, 1 if self.t % 2 == 0 else 0, 0], dtype=np.int8)

    def _obs(self) -> np.ndarray:
        return np.array([self.t / self.length, self.t % 2], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), self._info()

    def _info(self) -> dict:
        return {"action_mask": self._mask()} if self.report_mask else {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        if not self._mask()[action]:
            raise ValueError(f"MaskedTrap: action {action} is not allowed at step {self.t}")
        reward = (0.1, 1.0, 5.0)[int(action)]
        self.t += 1
        return self._obs(), reward, False, self.t >= self.length, self._info()


class MultiSpaces(gym.Env):
    """Every leaf kind in one nested ``Dict``/``Tuple`` observation (a uint8 image, a float64
    vector, Discrete, MultiDiscrete, MultiBinary); reward 1 when the action equals the
    Discrete entry ``cue``, episodes of 8 steps. Built to check plumbing, not learning."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Dict(
            {
                "camera": gym.spaces.Box(0, 255, (3, 8, 8), dtype=np.uint8),
                "arm": gym.spaces.Dict(
                    {
                        "joints": gym.spaces.Box(-1.0, 1.0, (3,), dtype=np.float64),
                        "gripper": gym.spaces.MultiBinary(2),
                    }
                ),
                "cue": gym.spaces.Discrete(3),
                "extra": gym.spaces.Tuple(
                    (gym.spaces.MultiDiscrete([2, 4]), gym.spaces.Box(-2, 2, (2,), np.int16))
                ),
            }
        )
        self.action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.observation_space.seed(int(self.np_random.integers(2**31)))
        self.t = 0
        self.obs = self.observation_space.sample()
        return self.obs, {}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        reward = 1.0 if int(action) == int(self.obs["cue"]) else 0.0
        self.t += 1
        self.obs = self.observation_space.sample()
        return self.obs, reward, False, self.t >= 8, {}


for _name, _cls in {
    "DiscreteChain": DiscreteChain,
    "DictTarget": DictTarget,
    "MaskedTrap": MaskedTrap,
    "MultiSpaces": MultiSpaces,
}.items():
    if f"dqnlib-test/{_name}-v0" not in gym.registry:
        gym.register(f"dqnlib-test/{_name}-v0", entry_point=_cls)


def flat_dict_target() -> gym.Env:
    """``DictTarget`` through gymnasium's ``FlattenObservation``: a float64 Box of 1 + 5."""
    return gym.wrappers.FlattenObservation(DictTarget())


if "dqnlib-test/FlatDictTarget-v0" not in gym.registry:
    gym.register("dqnlib-test/FlatDictTarget-v0", entry_point=flat_dict_target)


class StackedDict(gym.Env):
    """A ``Dict`` of a frame stack (``frames``: the last 4 uint8 8x8 frames, newest last, as
    ``FrameStackObservation`` gives them; the first stack of an episode repeats its first
    frame) and a float ``clock``. Random frames and rewards, episodes of 5 to 12 steps."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Dict(
            {
                "frames": gym.spaces.Box(0, 255, (4, 8, 8), dtype=np.uint8),
                "clock": gym.spaces.Box(0.0, 1.0, (1,), dtype=np.float32),
            }
        )
        self.action_space = gym.spaces.Discrete(2)

    def _obs(self) -> dict[str, Any]:
        return {"frames": np.stack(self.stack), "clock": np.array([self.t / 12], np.float32)}

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        first = self.np_random.integers(0, 256, (8, 8), dtype=np.uint8)
        self.stack, self.t = [first] * 4, 0
        self.length = int(self.np_random.integers(5, 13))
        return self._obs(), {}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        self.t += 1
        self.stack = [*self.stack[1:], self.np_random.integers(0, 256, (8, 8), dtype=np.uint8)]
        done = self.t >= self.length
        return self._obs(), float(self.np_random.normal()), done and action == 0, done, {}


if "dqnlib-test/StackedDict-v0" not in gym.registry:
    gym.register("dqnlib-test/StackedDict-v0", entry_point=StackedDict)


class Dials(gym.Env):
    """``MultiDiscrete([3, 4], start=[-1, 0])`` actions: set two dials to the targets the
    observation shows (``Box``: target 1 in {-1, 0, 1} and target 2 / 3 in {0, .., 1}, drawn
    at reset). Each step pays 0.5 per dial on target; episodes of 4 steps, optimum 4.0. The
    env raises on a value outside either dial's range."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.action_space = gym.spaces.MultiDiscrete([3, 4], start=[-1, 0])

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.targets = (int(self.np_random.integers(-1, 2)), int(self.np_random.integers(4)))
        self.t = 0
        return np.array([self.targets[0], self.targets[1] / 3], np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        first, second = (int(a) for a in action)
        if first not in (-1, 0, 1) or second not in range(4):
            raise ValueError(f"Dials: action {action!r} is outside the dials' ranges")
        self.t += 1
        reward = 0.5 * (first == self.targets[0]) + 0.5 * (second == self.targets[1])
        obs = np.array([self.targets[0], self.targets[1] / 3], np.float32)
        return obs, reward, False, self.t >= 4, {}


if "dqnlib-test/Dials-v0" not in gym.registry:
    gym.register("dqnlib-test/Dials-v0", entry_point=Dials)


class TextObservation(gym.Env):
    """A ``Text`` observation, which no network encodes: the library must refuse it."""

    observation_space = gym.spaces.Text(8)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[str, dict]:
        super().reset(seed=seed)
        return "hello", {}

    def step(self, action: int) -> tuple[str, float, bool, bool, dict]:
        return "hello", 0.0, True, False, {}


if "dqnlib-test/TextObservation-v0" not in gym.registry:
    gym.register("dqnlib-test/TextObservation-v0", entry_point=TextObservation)
