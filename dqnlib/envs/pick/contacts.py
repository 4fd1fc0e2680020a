"""The object's contacts with the fingers, their pads and the table, as explicit MuJoCo pairs.

A contact MuJoCo generates between two geoms takes the friction of the geom with the higher
``priority`` (or the larger of the two at equal priority), so with the pads and the table
winning priority the object's own friction never entered a contact. Each of these five
contacts is an explicit ``<pair>`` instead (MuJoCo then skips the generated one), whose
friction is the product of the two geoms' sliding frictions, as for a real pair of
surfaces whose coefficient is measured against a reference surface of friction 1 (the
table's): an object of friction 1.0 meets the 1.5 pads at 1.5 and the table at 1.0 (the
values before), one of 0.05 meets them at 0.075 and 0.05. The pairs keep the softness
(``solref``, ``solimp``) the pads and the table imposed before (the fingers' behind the pads:
MuJoCo's default). ``ContactPairs.update``
recomputes the products from the geoms' frictions after they change (each episode).
"""

from __future__ import annotations

import numpy as np

from dqnlib.envs.pick.objects import OBJECT_GEOM
from dqnlib.envs.pick.robot import FINGER_JOINTS, PAD_GEOMS, RobotSpec

# Torsional and rolling friction of the pairs (the pads' geoms', and the others' before).
_PAD_SPIN_ROLL = (0.01, 0.0001)
_TABLE_SPIN_ROLL = (0.005, 0.0001)


def _values(values: tuple[float, ...]) -> str:
    return " ".join(f"{v:g}" for v in values)


def contact_pairs_xml(
    robot: RobotSpec,
    table_geom: str,
    table_solref: tuple[float, float],
    table_solimp: tuple[float, float, float],
) -> str:
    """Return the ``<contact>`` body: the object against each pad and against the table.

    Args:
        robot: the robot's spec (the pads' softness).
        table_geom: the table geom's name.
        table_solref, table_solimp: the table's contact softness.

    Returns:
        MJCF ``<pair>`` elements (their frictions are set by ``ContactPairs.update``).
    """
    pads = "".join(
        f'<pair name="{pad}" geom1="{OBJECT_GEOM}" geom2="{pad}" condim="4" '
        f'solref="{_values(robot.pad_solref)}" solimp="{_values(robot.pad_solimp)}"/>'
        for pad in PAD_GEOMS
    )
    table = (
        f'<pair name="{table_geom}" geom1="{OBJECT_GEOM}" geom2="{table_geom}" condim="4" '
        f'solref="{_values(table_solref)}" solimp="{_values(table_solimp)}"/>'
    )
    fingers = "".join(
        f'<pair name="{finger}" geom1="{OBJECT_GEOM}" geom2="{finger}" condim="4"/>'
        for finger in FINGER_JOINTS  # each finger's geom is named as its joint
    )
    return pads + fingers + table


class ContactPairs:
    """Keeps the explicit pairs' frictions the products of their geoms' frictions.

    Args:
        model: the compiled scene (with ``contact_pairs_xml`` in its ``<contact>``).
        table_geom: the table geom's name.
    """

    def __init__(self, model, table_geom: str) -> None:
        self._pairs = [
            (model.pair(name).id, model.geom(name).id, spin_roll)
            for name, spin_roll in (
                *((pad, _PAD_SPIN_ROLL) for pad in PAD_GEOMS),
                *((finger, _TABLE_SPIN_ROLL) for finger in FINGER_JOINTS),
                (table_geom, _TABLE_SPIN_ROLL),
            )
        ]
        self._object = model.geom(OBJECT_GEOM).id

    def update(self, model) -> None:
        """Set each pair's friction from its geoms' sliding frictions (call after changing them)."""
        mu = float(model.geom_friction[self._object, 0])
        for pair, other, (spin, roll) in self._pairs:
            sliding = mu * float(model.geom_friction[other, 0])
            model.pair_friction[pair] = np.array([sliding, sliding, spin, roll, roll])
