"""Named randomisation levels: ``PickEnv(randomisation="standard")`` turns on every physical
and visual option at once, at documented ranges.

``standard`` (the ranges a policy meant for a real cell should hold under):

- objects: all five shapes, mass x0.5-2 of the nominal, size +-20 % (the mesh shapes keep
  their size: a compiled mesh cannot be rescaled), friction 0.4-1.2, spawn yaw +-90 deg;
- looks: lighting x0.5-1.5, random object colours, the checker texture in half the episodes,
  camera jitter +-1 cm and +-2 deg;
- sensors: noise at ``noise.SENSOR_NOISE``'s per-channel levels, one step of observation
  latency.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from dqnlib.envs.pick.objects import SHAPES, ObjectSpec
from dqnlib.envs.pick.randomisation import RandomisationSpec

STANDARD = RandomisationSpec(
    light_intensity=(0.5, 1.5),
    object_colour=True,
    object_texture=True,
    camera_position=0.01,
    camera_angle=math.radians(2.0),
    sensor_noise=True,
    latency=1,
)
"""The look and sensor part of the ``standard`` level."""


def standard_objects(spec: ObjectSpec) -> ObjectSpec:
    """``spec`` with the object ranges of the ``standard`` level around its nominal values.

    Args:
        spec: The objects' nominal spec.

    Returns:
        The spec with every shape and the mass, size, friction and yaw ranges drawn.
    """
    return dataclasses.replace(
        spec,
        shapes=SHAPES,
        mass_range=(0.5 * spec.mass, 2.0 * spec.mass),
        half_size_range=(0.8 * spec.half_size, 1.2 * spec.half_size),
        friction_range=(0.4, 1.2),
        yaw_range=(-math.pi / 2, math.pi / 2),
    )


LEVELS = ("standard",)
"""The named levels ``PickEnv(randomisation=...)`` takes."""


def level(name: str, objects: ObjectSpec | None) -> tuple[RandomisationSpec, ObjectSpec]:
    """The randomisation and object specs of the level ``name``.

    Args:
        name: A level of ``LEVELS``.
        objects: The nominal objects (None: ``ObjectSpec()``).

    Returns:
        The randomisation spec and the objects with their ranges.

    Raises:
        ValueError: If ``name`` is no level.
    """
    if name not in LEVELS:
        raise ValueError(f"randomisation level must be one of {LEVELS}, got {name!r}")
    return STANDARD, standard_objects(objects or ObjectSpec())


def resolve(randomisation: Any, objects: ObjectSpec | None) -> tuple[Any, ObjectSpec | None]:
    """A level's name turned into its specs; anything else passed through.

    Args:
        randomisation: A level's name, a ``RandomisationSpec``, a dict of its fields or None.
        objects: The objects asked for.

    Returns:
        The randomisation and objects for the env.

    Raises:
        ValueError: If ``randomisation`` is a string that names no level.
    """
    if isinstance(randomisation, str):
        return level(randomisation, objects)
    return randomisation, objects
