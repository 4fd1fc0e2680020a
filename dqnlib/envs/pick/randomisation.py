"""The randomisation part for sim-to-real: lighting, object colour and texture, camera pose
jitter, the pads' friction, observation noise and latency, actuation delay. Each is off by
default.

Everything is drawn from the randomiser's own generator, seeded from the episode's reset
seed, so turning one on changes what it should and nothing else: the object, the start and
the physics stay those of the same seed without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dqnlib.envs.pick._deps import mujoco
from dqnlib.envs.pick.delays import DelayLine
from dqnlib.envs.pick.noise import SENSOR_COMMAND_MASK, channel_noise
from dqnlib.envs.pick.objects import OBJECT_GEOM
from dqnlib.envs.pick.observation import OBS_SIZE
from dqnlib.envs.pick.robot import PAD_GEOMS

TEXTURED_MATERIAL = "object_checker"
_STREAM = 0x5EED  # the randomiser's generator: SeedSequence(seed, spawn_key=(_STREAM,))


def _check_pair(name: str, value: tuple[float, float] | None) -> None:
    if value is not None and (len(value) != 2 or not 0 <= value[0] <= value[1]):
        raise ValueError(f"{name} must be (low, high) with 0 <= low <= high, got {value}")


@dataclass(frozen=True)
class RandomisationSpec:
    """What is randomised, and how much; everything off by default.

    Attributes:
        light_intensity: (low, high) factor on every light's diffuse and the headlight, drawn
            per episode; None keeps the lighting.
        light_position: largest shift of each light along each axis per episode (m).
        object_colour: draw the object's RGB colour uniformly per episode.
        object_texture: give the object a checker texture in half the episodes.
        camera_position: largest shift of each camera along each axis per episode (m).
        camera_angle: largest turn of each camera about each axis per episode (rad).
        pad_friction: (low, high) sliding friction of the finger pads, drawn per episode (the
            object's own is ``ObjectSpec.friction_range``); None keeps ``RobotSpec``'s.
        observation_noise: standard deviation of Gaussian noise added to every measured value
            of the vector (and ``proprio``) observation, per step; never to the flags nor to
            the command (``noise``).
        sensor_noise: add noise at ``noise.SENSOR_NOISE``'s per-channel sensor levels.
        image_noise: standard deviation of Gaussian noise added to every image pixel (levels of
            0-255), per step.
        latency: steps by which the measured observation (sensors and images) lags the
            simulation (0: none); the command fields are always the current command.
        actuation_delay: steps by which a command reaches the arm (0: none); the observed
            command is the one sent.
    """

    light_intensity: tuple[float, float] | None = None
    light_position: float = 0.0
    object_colour: bool = False
    object_texture: bool = False
    camera_position: float = 0.0
    camera_angle: float = 0.0
    pad_friction: tuple[float, float] | None = None
    observation_noise: float = 0.0
    sensor_noise: bool = False
    image_noise: float = 0.0
    latency: int = 0
    actuation_delay: int = 0

    def __post_init__(self) -> None:
        _check_pair("light_intensity", self.light_intensity)
        _check_pair("pad_friction", self.pad_friction)
        for name in (
            "light_position",
            "camera_position",
            "camera_angle",
            "observation_noise",
            "image_noise",
        ):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("latency", "actuation_delay"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @classmethod
    def of(cls, value: RandomisationSpec | dict[str, Any] | None) -> RandomisationSpec:
        """A spec from a spec, a dict of its fields (as a JSON config gives), or None."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, dict):
            raise ValueError(f"randomisation must be a RandomisationSpec or a dict, got {value!r}")
        unknown = set(value) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"randomisation has unknown keys {sorted(unknown)}")
        ranges = ("light_intensity", "pad_friction")
        pairs = {k: tuple(v) for k, v in value.items() if k in ranges and v is not None}
        return cls(**{**value, **pairs})


def texture_assets_xml() -> str:
    """The checker texture and material ``object_texture`` switches the object to."""
    return f"""
<texture name="{TEXTURED_MATERIAL}" type="2d" builtin="checker" width="64" height="64"
         rgb1="0.9 0.9 0.9" rgb2="0.1 0.1 0.1"/>
<material name="{TEXTURED_MATERIAL}" texture="{TEXTURED_MATERIAL}" texrepeat="3 3"/>
"""


class Randomiser:
    """Applies a ``RandomisationSpec`` to a compiled model each episode and to each observation.

    Args:
        model: the compiled scene (with ``texture_assets_xml`` in its assets).
        spec: what to randomise.
        proprio_index: where an observation's ``proprio`` part comes from in the sensor
            vector (``observation.PROPRIO_OF``; None without one).
    """

    def __init__(
        self, model, spec: RandomisationSpec, proprio_index: np.ndarray | None = None
    ) -> None:
        self.spec = spec
        every = np.arange(OBS_SIZE)
        self._index = {
            "vector": every,
            "proprio": every if proprio_index is None else proprio_index,
        }
        self._rng = np.random.default_rng()
        self._geom = model.geom(OBJECT_GEOM).id
        self._material = model.material(TEXTURED_MATERIAL).id
        self._pads = [model.geom(pad).id for pad in PAD_GEOMS]
        self._nominal = {
            "light_diffuse": model.light_diffuse.copy(),
            "light_pos": model.light_pos.copy(),
            "headlight": model.vis.headlight.diffuse.copy(),
            "cam_pos": model.cam_pos.copy(),
            "cam_quat": model.cam_quat.copy(),
            "geom_rgba": model.geom_rgba[self._geom].copy(),
            "geom_matid": int(model.geom_matid[self._geom]),
        }
        self._latency = DelayLine(spec.latency)
        self.actuation = DelayLine(spec.actuation_delay)
        self._std = channel_noise(spec.observation_noise, spec.sensor_noise)
        self._noisy_channels = bool(self._std.any())

    def seed(self, seed: int | None) -> None:
        """Restart the randomiser's generator from an episode's reset seed (None: unchanged)."""
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_STREAM,)))

    def episode(self, model) -> None:
        """Draw this episode's lighting, object look, camera poses and pad friction into
        ``model`` (the env then updates the contact pairs' frictions)."""
        s, rng, nominal = self.spec, self._rng, self._nominal
        if s.light_intensity:
            factor = rng.uniform(*s.light_intensity)
            model.light_diffuse[:] = np.clip(nominal["light_diffuse"] * factor, 0.0, 1.0)
            model.vis.headlight.diffuse[:] = np.clip(nominal["headlight"] * factor, 0.0, 1.0)
        if s.light_position:
            shift = rng.uniform(-s.light_position, s.light_position, nominal["light_pos"].shape)
            model.light_pos[:] = nominal["light_pos"] + shift
        if s.object_colour:
            model.geom_rgba[self._geom, :3] = rng.uniform(0.0, 1.0, 3)
        if s.object_texture:
            textured = bool(rng.integers(2))
            model.geom_matid[self._geom] = self._material if textured else nominal["geom_matid"]
        if s.camera_position:
            shift = rng.uniform(-s.camera_position, s.camera_position, nominal["cam_pos"].shape)
            model.cam_pos[:] = nominal["cam_pos"] + shift
        if s.camera_angle:
            for camera, quat in enumerate(nominal["cam_quat"]):
                turn = rng.uniform(-s.camera_angle, s.camera_angle, 3)
                delta = np.zeros(4)
                mujoco.mju_axisAngle2Quat(
                    delta, turn / (np.linalg.norm(turn) + 1e-12), float(np.linalg.norm(turn))
                )
                mujoco.mju_mulQuat(model.cam_quat[camera], quat, delta)
        if s.pad_friction:
            model.geom_friction[self._pads, 0] = rng.uniform(*s.pad_friction)

    def observe(self, observation: Any, *, first: bool) -> Any:
        """The observation the policy gets: its measured part noisy and ``latency`` steps old
        (at an episode's start, the first observation repeated), its command part current."""
        noisy = self._noisy(observation)
        late = self._latency.restart(noisy) if first else self._latency.push(noisy)
        if not self.spec.latency:
            return late
        if isinstance(late, dict):
            return {key: self._current_command(key, value, observation[key])
                    for key, value in late.items()}  # fmt: skip
        return self._current_command(_kind(late), late, observation)

    def _current_command(self, kind: str, late: np.ndarray, now: np.ndarray) -> np.ndarray:
        if kind == "image":
            return late
        mask = SENSOR_COMMAND_MASK[self._index[kind]]
        out = late.copy()
        out[mask] = now[mask]
        return out

    def _noisy(self, observation: Any) -> Any:
        if isinstance(observation, dict):
            return {key: self._noisy_array(key, value) for key, value in observation.items()}
        return self._noisy_array(_kind(observation), observation)

    def _noisy_array(self, kind: str, array: np.ndarray) -> np.ndarray:
        if kind == "image":
            if not self.spec.image_noise:
                return array
            noise = self._rng.normal(0.0, self.spec.image_noise, array.shape)
            return np.clip(np.rint(array + noise), 0, 255).astype(np.uint8)
        if not self._noisy_channels:
            return array
        std = self._std[self._index[kind]]
        return (array + self._rng.normal(0.0, 1.0, array.shape) * std).astype(array.dtype)


def _kind(array: np.ndarray) -> str:
    return "image" if array.dtype == np.uint8 else "vector"
