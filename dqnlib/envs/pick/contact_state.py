"""What the contacts tell the task: which pads touch the object, whether it rests on the
table, and how hard the gripper presses on the table, directly or through the object."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dqnlib.envs.pick._deps import mujoco
from dqnlib.envs.pick.objects import OBJECT_GEOM
from dqnlib.envs.pick.robot import PAD_GEOMS


@dataclass(frozen=True)
class Touch:
    """The contacts after a step (forces in N).

    Attributes:
        left, right: the left or right pad touches the object.
        object_on_table: the object touches the table.
        robot_on_table: the normal force of the robot's contacts with the table.
        through_object: the gripper's downward push on an object resting on the table, up
            to what the table bears (pressing on the table through the object).
    """

    left: bool
    right: bool
    object_on_table: bool
    robot_on_table: float
    through_object: float


class ContactReader:
    """Reads a ``Touch`` from MuJoCo's contacts.

    Args:
        model: the compiled scene.
        table_geom: the table geom's name.
    """

    def __init__(self, model, table_geom: str) -> None:
        self.model = model
        self._pads = [model.geom(g).id for g in PAD_GEOMS]
        self._object = model.geom(OBJECT_GEOM).id
        self._table = model.geom(table_geom).id
        self._force = np.zeros(6)

    def read(self, data) -> Touch:
        """The contacts in ``data`` now.

        Args:
            data: the simulation's state (after a step or ``mj_forward``).

        Returns:
            The ``Touch`` they make.
        """
        left = right = on_table = False
        robot_on_table = object_on_table = pushed_down = 0.0
        for i, (g1, g2) in enumerate(data.contact.geom[: data.ncon]):
            other = g2 if g1 == self._object else g1 if g2 == self._object else -1
            if other == self._table:
                on_table = True
                object_on_table += self._normal_force(data, i)
                continue
            if other == self._pads[0]:
                left = True
            elif other == self._pads[1]:
                right = True
            elif other == -1:
                if self._table in (g1, g2):
                    robot_on_table += self._normal_force(data, i)
                continue
            pushed_down += self._downward_push(data, i, on_object_as_second=g2 == self._object)
        # Pushing the object down while it rests on the table presses on the table through it:
        # the gripper's downward push on the object, up to what the table bears.
        through_object = min(pushed_down, object_on_table) if on_table else 0.0
        return Touch(left, right, on_table, robot_on_table, through_object)

    def _normal_force(self, data, contact: int) -> float:
        mujoco.mj_contactForce(self.model, data, contact, self._force)
        return abs(float(self._force[0]))

    def _downward_push(self, data, contact: int, *, on_object_as_second: bool) -> float:
        """The downward force (N) a gripper contact exerts on the object (0 if upward)."""
        mujoco.mj_contactForce(self.model, data, contact, self._force)
        frame = data.contact[contact].frame.reshape(3, 3)  # rows: normal, tangents
        vertical = float(frame[:, 2] @ self._force[:3])  # world z of the force on geom 2
        on_object = vertical if on_object_as_second else -vertical
        return max(-on_object, 0.0)
