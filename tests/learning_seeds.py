"""The training seeds of the learning tests (marker ``learning``).

A learning test trains and asserts an outcome; it takes each training seed from
``seed(n)``: ``n`` in the normal suite, ``n + DQNLIB_TEST_SEED_OFFSET`` when
``tests/seed_check.py`` re-runs the learning tests on further seeds to find an assertion
that holds only for the seeds it was written with (tuned to one machine, not to the
method). Evaluation seeds stay fixed: they pick held-out start states, not the run.
"""

from __future__ import annotations

import os

OFFSET_VARIABLE = "DQNLIB_TEST_SEED_OFFSET"
OFFSET = int(os.environ.get(OFFSET_VARIABLE, "0"))


def seed(base: int = 0) -> int:
    """The training seed a learning test written for seed ``base`` uses in this session."""
    return base + OFFSET
