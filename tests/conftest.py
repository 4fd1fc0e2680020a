"""Suite-wide fixtures."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _denormals_kept_between_tests():
    """``build_trainer`` flushes denormals for the whole process (``Config.flush_denormal``);
    restore a fresh process's mode after each test so that no test sees another's setting
    (hypothesis, for one, refuses to draw floats while subnormals are flushed)."""
    yield
    torch.set_flush_denormal(False)


# The README's command runs the suite in two processes, handing out whole files in collection
# order (pytest-xdist, --dist loadfile): the slowest files go first, so that neither process
# is left alone with one at the end (test_spaces.py, last in name order, took two minutes).
SLOW_FILES_FIRST = (
    "test_spaces.py",
    "test_hostile.py",
    "test_experiments.py",
    "test_learning.py",
    "test_cli_import.py",
    "test_crash.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(SLOW_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file's order
