"""Observation spaces: how each gymnasium space is stored in replay and handed to a network.

Every observation becomes one numpy array per env (``ObservationLayout.encode``):

- ``Box``: its own shape and dtype, except floating dtypes, which are cast once to float32
  (the networks' dtype); integer and bool boxes (uint8 pixels) keep theirs.
- ``Discrete``: one int64 (the value itself, ``start`` included; the network one-hot encodes it).
- ``MultiDiscrete``: its int64 vector; ``MultiBinary``: its int8 bits.
- ``Dict`` and ``Tuple`` (nested too): a numpy *structured* array, one field per leaf entry in
  the leaf's own stored dtype (uint8 images stay uint8), named by its path (``"camera"``,
  ``"arm.joints"``, ``"0"`` for a Tuple's first entry). Replay, n-step windows and checkpoints
  handle it as any other array; ``as_tensors`` hands the network a ``dict`` of tensors.

A ``Dict`` entry named ``action_mask`` (``MASK_KEY``) is the legal-action mask of that step
(True or 1 = allowed): acting, evaluation and the targets respect it. ``InfoActionMask`` moves
an env's ``info["action_mask"]`` into such an entry. Spaces that cannot be encoded (``Text``,
``Graph``, ``Sequence``, ``OneOf``, or a space type gymnasium does not define) are refused by
``observation_layout`` with a ``SpaceError`` naming them.
"""

from dqnlib.spaces.actions import action_offset
from dqnlib.spaces.layout import (
    ABSURD,
    MASK_KEY,
    ObservationLayout,
    SpaceError,
    leaf_dtype,
    leaves,
    observation_layout,
)
from dqnlib.spaces.records import space_from_record, space_record
from dqnlib.spaces.tensors import Observation, as_tensors, mask_of, to_tensor

__all__ = [
    "ABSURD",
    "MASK_KEY",
    "Observation",
    "ObservationLayout",
    "SpaceError",
    "action_offset",
    "as_tensors",
    "leaf_dtype",
    "leaves",
    "mask_of",
    "observation_layout",
    "space_from_record",
    "space_record",
    "to_tensor",
]
