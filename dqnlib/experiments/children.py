"""What the child processes of an experiment share, however they are started."""

from __future__ import annotations

import signal


def die_with_parent() -> None:
    """In the child (Linux): get SIGTERM when the experiment process dies, so a killed
    experiment leaves no run training on its own (its checkpoints stay)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
