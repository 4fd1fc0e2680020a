"""`SequenceReplay`: the sequence storage and a sampler behind the one door, `extend`.

Transitions come in as for any replay (one step each, from a collector); a
``SequenceCutter`` cuts them into sequences (``dqnlib.replay.sequences``), a
``SequenceStorage`` keeps them in a ring, and any ``Sampler`` (uniform, prioritized) picks
sequences: a sequence is one slot, its priority one number (R2D2's mix, from the rule).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dqnlib.replay.batch import Batch, check_batch_size
from dqnlib.replay.samplers import Sampler, UniformSampler
from dqnlib.replay.sequences import SequenceCutter, SequenceLayout

_STEP_FIELDS = ("action", "reward", "discount", "bootstrap", "mask")


class SequenceStorage:
    """A ring of ``capacity`` sequences in fixed slots (``layout.steps`` steps each, one
    observation more), allocated at the first sequence (its state fixes the state size).

    Args:
        capacity: Sequences held (> 0).
        layout: The sequences' layout.
        observation_shape: One observation's shape.
        observation_dtype: The observations' dtype.
        action_shape: One action's shape; default ``()``.
        action_dtype: The actions' dtype; default int64.
    """

    def __init__(
        self,
        capacity: int,
        layout: SequenceLayout,
        observation_shape: Sequence[int],
        observation_dtype: Any,
        action_shape: Sequence[int] = (),
        action_dtype: Any = np.int64,
    ) -> None:
        self.capacity, self.layout = int(capacity), layout
        self.observation_shape, self.observation_dtype = tuple(observation_shape), observation_dtype
        self.action_shape, self.action_dtype = tuple(action_shape), action_dtype
        self.arrays: dict[str, np.ndarray] = {}
        self.cursor, self.size = 0, 0

    def __len__(self) -> int:
        return self.size

    def _allocate(self, state_size: int) -> None:
        c, t = self.capacity, self.layout.steps
        self.arrays = {
            "obs": np.zeros((c, t + 1, *self.observation_shape), dtype=self.observation_dtype),
            "action": np.zeros((c, t, *self.action_shape), dtype=self.action_dtype),
            "reward": np.zeros((c, t), dtype=np.float32),
            "discount": np.zeros((c, t), dtype=np.float32),
            "bootstrap": np.zeros((c, t), dtype=np.int64),
            "mask": np.zeros((c, t), dtype=bool),
            "state": np.zeros((c, state_size), dtype=np.float32),
        }

    def add(self, sequences: list[dict[str, Any]]) -> np.ndarray:
        """Write sequences (``SequenceCutter``'s dicts) into the next slots.

        Args:
            sequences: The sequences.

        Returns:
            int64 slots, in order.
        """
        if sequences and not self.arrays:
            self._allocate(len(sequences[0]["state"]))
        slots = []
        for sequence in sequences:
            slot, self.cursor = self.cursor, (self.cursor + 1) % self.capacity
            self.size = min(self.size + 1, self.capacity)
            steps, burn = len(sequence["action"]), int(sequence["burn"])
            a = self.arrays
            for name in ("obs", *_STEP_FIELDS):
                a[name][slot] = 0
            a["obs"][slot, : steps + 1] = np.stack(sequence["obs"])
            a["action"][slot, :steps] = np.stack(sequence["action"])
            for name in ("reward", "discount", "bootstrap"):
                a[name][slot, :steps] = sequence[name]
            a["bootstrap"][slot, steps:] = steps  # padding points at the last observation
            a["mask"][slot, burn:steps] = True
            a["state"][slot] = sequence["state"]
            slots.append(slot)
        return np.array(slots, dtype=np.int64)

    def get(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The sequences at ``indices`` (copies), every field with leading dim batch.

        Args:
            indices: int64 slots.
        """
        return {name: value[indices] for name, value in self.arrays.items()}

    def state_dict(self) -> dict[str, Any]:
        """The filled arrays and the ring's position."""
        filled = {name: value[: self.size].copy() for name, value in self.arrays.items()}
        return {"arrays": filled, "cursor": self.cursor, "size": self.size}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()`` into a storage of the same capacity and layout.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.cursor, self.size = int(state["cursor"]), int(state["size"])
        arrays = state["arrays"]
        self.arrays = {}
        if arrays:
            self._allocate(arrays["state"].shape[1])
            for name, value in arrays.items():
                self.arrays[name][: self.size] = value


class SequenceReplay:
    """A replay of sequences for recurrent learning: cutter, storage and sampler.

    ``extend(transitions)`` takes one-step transitions with the actor's ``state`` (what a
    collector with a recurrent actor hands out) and returns the slots of the sequences they
    completed; ``sample(batch_size)`` draws ``batch_size`` sequences into a ``Batch`` with a
    time axis: ``obs`` ``[B, steps + 1, ...]`` (``next_obs`` is the same array), ``action``,
    ``reward`` (n-step sums), ``discount`` and ``mask`` ``[B, steps]``, ``state`` ``[B, S]``
    (the state before each sequence's first step) and ``extras["bootstrap"]`` ``[B, steps]``
    (the slot of each step's bootstrap observation).

    Args:
        capacity: Sequences held (> 0).
        layout: How episodes are cut.
        observation_shape: One observation's shape.
        observation_dtype: The observations' dtype.
        n_step: The most rewards summed per target.
        gamma: The discount factor.
        sampler: Which sequences a batch uses; None: ``UniformSampler(seed)``.
        action_shape: One action's shape; default ``()``.
        action_dtype: The actions' dtype; default int64.
        num_envs: The envs whose streams arrive.
        seed: Seeds the default sampler (ignored with ``sampler``).

    Raises:
        ValueError: If ``capacity`` is not > 0.
    """

    def __init__(
        self,
        capacity: int,
        layout: SequenceLayout,
        observation_shape: Sequence[int],
        observation_dtype: Any,
        *,
        n_step: int = 1,
        gamma: float = 0.99,
        sampler: Sampler | None = None,
        action_shape: Sequence[int] = (),
        action_dtype: Any = np.int64,
        num_envs: int = 1,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        if (
            isinstance(capacity, bool)
            or not isinstance(capacity, (int, np.integer))
            or capacity < 1
        ):
            raise ValueError(f"capacity must be an int > 0 (sequences), got {capacity!r}")
        self.layout = layout
        self.cutter = SequenceCutter(layout, n_step, gamma, num_envs)
        self.storage = SequenceStorage(
            capacity, layout, observation_shape, observation_dtype, action_shape, action_dtype
        )
        self.sampler: Sampler = UniformSampler(seed) if sampler is None else sampler

    def __len__(self) -> int:
        return len(self.storage)

    @property
    def uses_priorities(self) -> bool:
        """Whether ``update_priorities`` changes anything (the sampler's declaration)."""
        return self.sampler.uses_priorities

    def fill_levels(self) -> dict[str, int]:
        """Sequences held (``main``)."""
        return {"main": len(self.storage)}

    def extend(
        self, transitions: Mapping[str, np.ndarray], parts: np.ndarray | None = None
    ) -> np.ndarray:
        """Take one-step transitions; store the sequences they complete.

        Args:
            transitions: Arrays by name with one common leading length, ``state`` among them.
            parts: Each transition's part: all 0 here (one part); None: part 0.

        Returns:
            int64 slots of the sequences completed, in order.

        Raises:
            ValueError: If a part is not 0, or the transitions carry no ``state``.
        """
        if parts is not None and np.any(np.asarray(parts) != 0):
            raise ValueError("parts: a sequence replay of one part takes only part 0")
        slots = self.storage.add(self.cutter.add(transitions))
        if len(slots):
            self.sampler.on_add(slots)
        return slots

    def sample(self, batch_size: int, step: int = 0) -> Batch:
        """Draw ``batch_size`` sequences (with replacement).

        Args:
            batch_size: Sequences to draw (an int > 0).
            step: The env step, for annealed samplers.

        Returns:
            The batch, with a time axis (see the class).

        Raises:
            ValueError: If ``batch_size`` <= 0 or no sequence is stored yet.
        """
        check_batch_size(batch_size)
        if len(self.storage) == 0:
            raise ValueError("cannot sample from a sequence replay that holds no sequence yet")
        indices, weights = self.sampler.sample(len(self.storage), batch_size, step)
        data = self.storage.get(indices)
        obs = data["obs"]
        return Batch(
            obs,
            data["action"],
            data["reward"],
            data["discount"],
            obs,
            weights,
            indices,
            mask=data["mask"],
            state=data["state"],
            extras={"bootstrap": data["bootstrap"]},
        )

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Give sampled sequences priority |td_errors| (one value per sequence).

        Args:
            indices: The batch's ``indices``.
            td_errors: Per-sequence priorities (R2D2's mix), same shape.

        Raises:
            ValueError: If the shapes differ.
        """
        indices, td_errors = np.asarray(indices, dtype=np.int64), np.asarray(td_errors)
        if indices.shape != td_errors.shape:
            raise ValueError(f"td_errors: shape {td_errors.shape} != indices {indices.shape}")
        self.sampler.update_priorities(indices, np.abs(td_errors, dtype=np.float64))

    def state_dict(self) -> dict[str, Any]:
        """Storage, sampler and the cutter's pending steps."""
        return {
            "storage": self.storage.state_dict(),
            "sampler": self.sampler.state_dict(),
            "cutter": self.cutter.state_dict(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()`` into a replay built with the same arguments.

        Args:
            state: What ``state_dict()`` returned.
        """
        self.storage.load_state_dict(state["storage"])
        self.sampler.load_state_dict(state["sampler"])
        self.cutter.load_state_dict(state["cutter"])
