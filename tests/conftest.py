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
