"""The object manager part: the object's MJCF, and spawning it with randomised properties.

Five shapes, drawn per episode from ``ObjectSpec.shapes``: a cube (any yaw fits the open
gripper), a long box (graspable only across its width: the gripper must turn to it), a
cylinder lying on its side (graspable only across its axis), and two meshes (``meshes``): a
hexagonal prism standing up and a hexagonal bar lying on a flat. A compiled model's geom may
change type, size and mesh, so one geom serves every shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dqnlib.envs.pick import meshes
from dqnlib.envs.pick._deps import mujoco
from dqnlib.envs.pick._geometry import yaw_quat
from dqnlib.envs.pick.meshes import MESH_SHAPES

OBJECT_BODY = "object"
OBJECT_GEOM = "object"
SHAPES = ("cube", "long_box", "cylinder", *MESH_SHAPES)
# A lying cylinder's axis (its local z) along the world x axis, before its yaw.
_LYING = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])


def _check_range(name: str, value: tuple[float, float] | None, low: float = -np.inf) -> None:
    if value is None:
        return
    if len(value) != 2 or not value[0] <= value[1] or value[0] < low:
        raise ValueError(f"{name} must be (low, high) with {low} <= low <= high, got {value}")


@dataclass(frozen=True)
class ObjectSpec:
    """The object (a box) and the ranges it is spawned from.

    Attributes:
        half_size: nominal half edge of the cube (m); 15 mm fits the 50 mm opening at any yaw.
            A long box is ``half_size`` wide and high and ``length_ratio`` times as long; a
            cylinder has radius ``half_size`` and is ``length_ratio`` times as long; the
            hexagonal prism and bar are ``half_size`` from centre to flats (the bar
            ``length_ratio`` times as long) and keep the nominal size under
            ``half_size_range`` (a compiled mesh cannot be rescaled).
        shapes: the shapes an episode draws from, uniformly (see ``SHAPES``).
        length_ratio: half length over ``half_size`` for the long box and the cylinder.
        mass: nominal mass (kg).
        friction: nominal sliding friction.
        x_range, y_range: spawn area of the object's centre on the table (m, world frame).
        yaw_range: spawn yaw (rad).
        half_size_range, mass_range, friction_range: when given, each episode draws the
            property uniformly from the range (domain randomisation); None keeps the nominal.
    """

    half_size: float = 0.015
    shapes: tuple[str, ...] = ("cube",)
    length_ratio: float = 2.5
    mass: float = 0.1
    friction: float = 1.0
    x_range: tuple[float, float] = (0.36, 0.50)
    y_range: tuple[float, float] = (-0.15, 0.15)
    yaw_range: tuple[float, float] = (-np.pi / 4, np.pi / 4)
    half_size_range: tuple[float, float] | None = None
    mass_range: tuple[float, float] | None = None
    friction_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        unknown = [shape for shape in self.shapes if shape not in SHAPES]
        if not self.shapes or unknown:
            raise ValueError(f"shapes must be a non-empty choice of {SHAPES}, got {self.shapes}")
        if not self.length_ratio >= 1:
            raise ValueError(f"length_ratio must be >= 1, got {self.length_ratio}")
        for name in ("half_size", "mass", "friction"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("x_range", "y_range", "yaw_range"):
            _check_range(name, getattr(self, name))
        for name in ("half_size_range", "mass_range", "friction_range"):
            _check_range(name, getattr(self, name), low=1e-6)


@dataclass(frozen=True)
class _Geometry:
    """The object's geom for one shape: MuJoCo type, mesh id (-1: none), size, the geom's pose
    in the body, half extents of its bounding box in the geom's frame, the extents observed
    (along length, width, height), inertia per kg and the rest orientation before the yaw."""

    type: int
    mesh: int
    size: np.ndarray
    pos: np.ndarray
    frame: np.ndarray
    halves: np.ndarray
    extents: np.ndarray
    unit_inertia: np.ndarray
    rest: np.ndarray
    rbound: float = 0.0

    def __post_init__(self) -> None:
        if not self.rbound:
            object.__setattr__(self, "rbound", float(np.linalg.norm(self.halves)))


def _compose(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The quaternion of rotating by ``second``, then by ``first``."""
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, first, second)
    return out


class ObjectManager:
    """Writes the object into the scene and places it at the start of each episode.

    Holds no random state: every draw comes from the generator passed to ``spawn``.
    ``shape`` and ``extents`` (half extents along the object's length, width and height, m)
    describe the object spawned last.
    """

    def __init__(self, spec: ObjectSpec | None = None) -> None:
        self.spec = spec or ObjectSpec()
        self._ids: tuple[int, int, int, int] | None = None
        self._bvh = slice(0, 0)
        self._scratch = None
        self._meshes: dict[str, int] = {}
        self.shape = self.spec.shapes[0]
        self.extents = np.full(3, self.spec.half_size)

    def assets_xml(self) -> str:
        """Return the mesh shapes' ``<mesh>`` assets (for ``<asset>``), at the nominal size."""
        return meshes.assets_xml(self.spec.half_size, self.spec.length_ratio)

    def body_xml(self) -> str:
        """Return the object's MJCF ``<body>`` (for ``<worldbody>``)."""
        s = self.spec
        return f"""
<body name="{OBJECT_BODY}" pos="{np.mean(s.x_range)} {np.mean(s.y_range)} {s.half_size}">
  <freejoint name="{OBJECT_BODY}"/>
  <geom name="{OBJECT_GEOM}" type="box" size="{s.half_size} {s.half_size} {s.half_size}"
        mass="{s.mass}" friction="{s.friction} 0.005 0.0001" condim="4"
        contype="1" conaffinity="3" rgba="1.0 0.6 0.1 1"/>
</body>
"""

    def bind(self, model) -> None:
        """Look up the object's ids in a compiled model (call once after compiling)."""
        body = model.body(OBJECT_BODY).id
        geom = model.geom(OBJECT_GEOM).id
        joint = model.body_jntadr[body]
        self._ids = (body, geom, int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint]))
        self._meshes = {shape: model.mesh(meshes.mesh_name(shape)).id for shape in MESH_SHAPES}
        start, count = int(model.body_bvhadr[body]), int(model.body_bvhnum[body])
        self._bvh = slice(start, start + count) if start >= 0 else slice(0, 0)
        # mj_setConst runs kinematics at qpos0 in the mjData it is given: keep that off the sim.
        self._scratch = mujoco.MjData(model)

    def _shape_geometry(self, model, shape: str, half: float) -> _Geometry:
        """How the object's geom is set for ``shape`` at half width ``half``."""
        length = self.spec.length_ratio * half
        identity = np.array([1.0, 0.0, 0.0, 0.0])
        if shape == "cylinder":
            radial = (3 * half**2 + (2 * length) ** 2) / 12.0
            return _Geometry(
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                mesh=-1,
                size=np.array([half, length, 0.0]),
                pos=np.zeros(3),
                frame=identity,
                halves=np.array([half, half, length]),
                extents=np.array([length, half, half]),  # along its axis (world x at yaw 0)
                unit_inertia=np.array([radial, radial, half**2 / 2.0]),  # local z: the axis
                rest=_LYING,
            )
        if shape in MESH_SHAPES:
            mesh = self._meshes[shape]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            corners = model.mesh_vert[start : start + count]  # in the mesh's own frame
            halves = np.abs(corners).max(axis=0)
            return _Geometry(
                type=mujoco.mjtGeom.mjGEOM_MESH,
                mesh=mesh,
                size=halves,
                pos=model.mesh_pos[mesh].copy(),
                frame=model.mesh_quat[mesh].copy(),
                halves=halves,
                extents=meshes.extents(shape, half, self.spec.length_ratio),
                unit_inertia=meshes.unit_inertia(shape, half, self.spec.length_ratio),
                rest=identity,
                rbound=float(np.linalg.norm(corners, axis=1).max()),
            )
        extents = np.array([length if shape == "long_box" else half, half, half])
        full = 2.0 * extents
        return _Geometry(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            mesh=-1,
            size=extents,
            pos=np.zeros(3),
            frame=identity,
            halves=extents,
            extents=extents,
            unit_inertia=np.array(
                [
                    full[1] ** 2 + full[2] ** 2,
                    full[0] ** 2 + full[2] ** 2,
                    full[0] ** 2 + full[1] ** 2,
                ]
            )
            / 12.0,
            rest=identity,
        )

    def _require_ids(self) -> tuple[int, int, int, int]:
        if self._ids is None:
            raise RuntimeError("call bind(model) before using the object manager")
        return self._ids

    def spawn(self, model, data, rng: np.random.Generator) -> None:
        """Draw the object's properties and pose from ``rng`` and write them into model/data.

        Changing a compiled model's geometry or inertia needs more than the raw fields: the box's
        bounding sphere (``geom_rbound``, broad phase) and boxes (``geom_aabb`` and the body's
        ``bvh_aabb``, mid phase) follow its size, and ``mujoco.mj_setConst`` recomputes what
        the compiler derived from the masses: ``body_subtreemass``, ``body_invweight0`` and
        ``dof_invweight0`` (constraint impedance scaling), ``dof_M0``, ``actuator_acc0``.
        Without it a 1.5 kg box kept the 0.1 kg box's subtree mass, so MuJoCo put its centre of
        mass (the origin of the free body's com-based spatial quantities) at 15 times its real
        position, some 6 m away, and the simulation blew up ("Nan, Inf or huge value in QACC",
        then MuJoCo's automatic reset). The contact margins and gaps are 0, so nothing else
        depends on the size. Call ``mujoco.mj_forward`` afterwards (the environment does).
        """
        body, geom, qadr, vadr = self._require_ids()
        s = self.spec
        # One shape draws nothing, so a single-shape spec keeps the draws it had before shapes.
        self.shape = (
            s.shapes[int(rng.integers(len(s.shapes)))] if len(s.shapes) > 1 else s.shapes[0]
        )
        half = rng.uniform(*s.half_size_range) if s.half_size_range else s.half_size
        mass = rng.uniform(*s.mass_range) if s.mass_range else s.mass
        friction = rng.uniform(*s.friction_range) if s.friction_range else s.friction
        x, y = rng.uniform(*s.x_range), rng.uniform(*s.y_range)
        yaw = rng.uniform(*s.yaw_range)
        if self.shape in MESH_SHAPES:
            half = s.half_size  # a compiled mesh keeps its size
        shape = self._shape_geometry(model, self.shape, half)
        model.geom_type[geom] = shape.type
        model.geom_dataid[geom] = shape.mesh
        model.geom_size[geom] = shape.size
        model.geom_pos[geom] = shape.pos
        model.geom_quat[geom] = shape.frame
        model.geom_rbound[geom] = shape.rbound
        model.geom_aabb[geom] = (0.0, 0.0, 0.0, *shape.halves)
        model.bvh_aabb[self._bvh] = (0.0, 0.0, 0.0, *shape.halves)  # the geom's own node
        model.geom_friction[geom, 0] = friction
        model.body_mass[body] = mass
        model.body_inertia[body] = mass * shape.unit_inertia
        mujoco.mj_setConst(model, self._scratch)
        self.extents = shape.extents
        data.qpos[qadr : qadr + 3] = (x, y, half)
        data.qpos[qadr + 3 : qadr + 7] = _compose(yaw_quat(yaw), shape.rest)
        data.qvel[vadr : vadr + 6] = 0.0

    def half_size(self, model) -> float:
        """Current half width (and half height) of the object (m): a cube's half edge, a long
        box's half width, a cylinder's radius."""
        geom = self._require_ids()[1]
        return float(model.geom_size[geom, 0 if self.shape == "cylinder" else 1])

    def grasp_yaw(self, data) -> float:
        """The yaw (rad, in [-pi/2, pi/2)) at which the fingers close across the object: across
        a long box's width, a cylinder's or a hexagonal bar's axis; for a cube and a hexagonal
        prism, the nearest to 0 of the yaws that close on two faces."""
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, self.quaternion(data))
        axis = rotation.reshape(3, 3)[:, 2 if self.shape == "cylinder" else 0]
        yaw = float(np.arctan2(axis[1], axis[0]))
        period = {"cube": np.pi / 2, "hex_prism": np.pi / 3}.get(self.shape, np.pi)
        return float((yaw + period / 2) % period - period / 2)

    def position(self, data) -> np.ndarray:
        """Object centre in the world frame (a view into ``data``)."""
        qadr = self._require_ids()[2]
        return data.qpos[qadr : qadr + 3]

    def quaternion(self, data) -> np.ndarray:
        """Object orientation (w, x, y, z) (a view into ``data``)."""
        qadr = self._require_ids()[2]
        return data.qpos[qadr + 3 : qadr + 7]
