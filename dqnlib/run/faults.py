"""Fault injection for crash tests: ``DQNLIB_FAULT=<point>`` kills the process at that point.

Random kill timing almost never lands inside a short critical section, so the code calls
``fault(point)`` at a few such places; a test sets the variable and runs dqnlib in a child
process. The points:

- ``run_log.truncate.mid``: the resume's CSV cut-back, half way through the temporary file.
- ``run_log.truncate.rename``: the cut-back, temporary file complete, before the rename.
- ``checkpoint.prune``: pruning, after an old manifest is deleted and before its payload.
"""

from __future__ import annotations

import os
import signal

ENV_VAR = "DQNLIB_FAULT"


def fault(point: str) -> None:
    """Kill this process with SIGKILL when ``DQNLIB_FAULT`` equals ``point``; else nothing."""
    if os.environ.get(ENV_VAR) == point:
        os.kill(os.getpid(), signal.SIGKILL)
