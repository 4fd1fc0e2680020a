"""The object manager part: the object's MJCF, and spawning it with randomised properties.

Three shapes, drawn per episode from ``ObjectSpec.shapes``: a cube (any yaw fits the open
gripper), a long box (graspable only across its width: the gripper must turn to it) and a
cylinder lying on its side (graspable only across its axis). A compiled model's geom may change
type and size between MuJoCo's primitives, so one geom serves every shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dqnlib.envs.pick._deps import mujoco
from dqnlib.envs.pick._geometry import yaw_quat

OBJECT_BODY = "object"
OBJECT_GEOM = "object"
SHAPES = ("cube", "long_box", "cylinder")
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
            cylinder has radius ``half_size`` and is ``length_ratio`` times as long.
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
        self.shape = self.spec.shapes[0]
        self.extents = np.full(3, self.spec.half_size)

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
        start, count = int(model.body_bvhadr[body]), int(model.body_bvhnum[body])
        self._bvh = slice(start, start + count) if start >= 0 else slice(0, 0)
        # mj_setConst runs kinematics at qpos0 in the mjData it is given: keep that off the sim.
        self._scratch = mujoco.MjData(model)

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
        self.shape = (
            s.shapes[int(rng.integers(len(s.shapes)))] if len(s.shapes) > 1 else s.shapes[0]
        )
        half = rng.uniform(*s.half_size_range) if s.half_size_range else s.half_size
        mass = rng.uniform(*s.mass_range) if s.mass_range else s.mass
        friction = rng.uniform(*s.friction_range) if s.friction_range else s.friction
        x, y = rng.uniform(*s.x_range), rng.uniform(*s.y_range)
        yaw = rng.uniform(*s.yaw_range)
        length = s.length_ratio * half
        if self.shape == "cylinder":
            model.geom_type[geom] = mujoco.mjtGeom.mjGEOM_CYLINDER
            model.geom_size[geom] = (half, length, 0.0)
            extents = np.array([length, half, half])  # along its axis (world x at yaw 0)
            radial = mass * (3 * half**2 + (2 * length) ** 2) / 12.0
            inertia = (radial, radial, mass * half**2 / 2.0)  # its local z is the axis
            quat = _compose(yaw_quat(yaw), _LYING)
        else:
            model.geom_type[geom] = mujoco.mjtGeom.mjGEOM_BOX
            extents = np.array([length if self.shape == "long_box" else half, half, half])
            model.geom_size[geom] = extents
            full = 2.0 * extents
            inertia = mass / 12.0 * np.array([full[1] ** 2 + full[2] ** 2,
                                              full[0] ** 2 + full[2] ** 2,
                                              full[0] ** 2 + full[1] ** 2])  # fmt: skip
            quat = yaw_quat(yaw)
        local = model.geom_size[geom] if self.shape != "cylinder" else (half, half, length)
        model.geom_rbound[geom] = float(np.linalg.norm(local))
        model.geom_aabb[geom] = (0.0, 0.0, 0.0, *local)
        model.bvh_aabb[self._bvh] = (0.0, 0.0, 0.0, *local)  # the geom's own node
        model.geom_friction[geom, 0] = friction
        model.body_mass[body] = mass
        model.body_inertia[body] = inertia
        mujoco.mj_setConst(model, self._scratch)
        self.extents = extents
        data.qpos[qadr : qadr + 3] = (x, y, half)
        data.qpos[qadr + 3 : qadr + 7] = quat
        data.qvel[vadr : vadr + 6] = 0.0

    @property
    def body_id(self) -> int:
        """The object body's id in the bound model."""
        return self._require_ids()[0]

    def half_size(self, model) -> float:
        """Current half width (and half height) of the object (m): a cube's half edge, a long
        box's half width, a cylinder's radius."""
        geom = self._require_ids()[1]
        return float(model.geom_size[geom, 0 if self.shape == "cylinder" else 1])

    def grasp_yaw(self, data) -> float:
        """The yaw (rad, in [-pi/2, pi/2)) at which the fingers close across the object: across
        a long box's width or a cylinder's axis; for a cube, the nearest to 0 of its four."""
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, self.quaternion(data))
        axis = rotation.reshape(3, 3)[:, 2 if self.shape == "cylinder" else 0]
        yaw = float(np.arctan2(axis[1], axis[0]))
        period = np.pi / 2 if self.shape == "cube" else np.pi
        return float((yaw + period / 2) % period - period / 2)

    def position(self, data) -> np.ndarray:
        """Object centre in the world frame (a view into ``data``)."""
        qadr = self._require_ids()[2]
        return data.qpos[qadr : qadr + 3]

    def quaternion(self, data) -> np.ndarray:
        """Object orientation (w, x, y, z) (a view into ``data``)."""
        qadr = self._require_ids()[2]
        return data.qpos[qadr + 3 : qadr + 7]
