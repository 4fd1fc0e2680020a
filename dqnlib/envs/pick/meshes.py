"""Mesh objects: a hexagonal prism standing up and a hexagonal bar lying on a flat.

Each is a convex mesh compiled into the scene at the spec's nominal size (a mesh cannot be
rescaled in a compiled model, so these two keep ``half_size`` and ``length_ratio`` whatever
the size randomisation). Vertices are given in the object's principal frame, centred on its
centre of mass, so MuJoCo leaves them as they are and the object's geom can switch to them.
"""

from __future__ import annotations

import numpy as np

MESH_SHAPES = ("hex_prism", "hex_bar")
_ANGLES = np.arange(6) * np.pi / 3  # vertices at 0, 60, ... degrees: flats face +-90 degrees


def mesh_name(shape: str) -> str:
    """The MJCF name of a mesh shape's asset."""
    return f"object_{shape}"


def _circumradius(half: float) -> float:
    """The hexagon's corner radius for a distance ``half`` from its centre to its flats."""
    return half / np.cos(np.pi / 6)


def vertices(shape: str, half: float, length_ratio: float) -> np.ndarray:
    """The (12, 3) corners of a mesh shape: ``half`` from its centre to its flats.

    ``hex_prism`` stands on a hexagon in the xy plane, ``half`` high either way, flats facing
    +-y (the fingers close on two flats). ``hex_bar`` lies along x, ``length_ratio * half``
    long either way, its hexagon in the yz plane resting on a flat (corners at +-y).
    """
    radius = _circumradius(half)
    ring = np.stack([radius * np.cos(_ANGLES), radius * np.sin(_ANGLES)], axis=1)
    if shape == "hex_prism":
        return np.array([(x, y, z) for z in (-half, half) for x, y in ring])
    if shape == "hex_bar":
        length = length_ratio * half
        # The ring in the yz plane: corners at +-y, flats facing up and down.
        return np.array([(x, y, z) for x in (-length, length) for y, z in ring])
    raise ValueError(f"shape must be one of {MESH_SHAPES}, got {shape!r}")


def assets_xml(half: float, length_ratio: float) -> str:
    """The ``<mesh>`` assets of every mesh shape (for ``<asset>``)."""
    out = []
    for shape in MESH_SHAPES:
        corners = " ".join(f"{v:.7f}" for v in vertices(shape, half, length_ratio).ravel())
        out.append(f'<mesh name="{mesh_name(shape)}" vertex="{corners}"/>')
    return "\n".join(out)


def extents(shape: str, half: float, length_ratio: float) -> np.ndarray:
    """Half extents of a mesh shape along its x, y and z axes (m)."""
    return np.abs(vertices(shape, half, length_ratio)).max(axis=0)


def unit_inertia(shape: str, half: float, length_ratio: float) -> np.ndarray:
    """Principal moments of inertia per kg of a solid mesh shape (kg m^2 / kg)."""
    radius = _circumradius(half)
    axial = 5.0 / 12.0 * radius**2  # a regular hexagon about its centre
    across = 5.0 / 24.0 * radius**2
    if shape == "hex_prism":
        side = across + (2 * half) ** 2 / 12.0
        return np.array([side, side, axial])
    length = 2 * length_ratio * half
    side = across + length**2 / 12.0
    return np.array([axial, side, side])
