"""What the Ray tests share: finding processes a run left behind."""

from __future__ import annotations

import os
from pathlib import Path


def processes_mentioning(text: str) -> list[str]:
    """Live processes that name ``text`` on their command line (Ray's raylet, GCS and workers
    name their session directory) or hold a file under it open (Ray's dashboard and
    runtime-env agents, whose command lines do not)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            named = text in cmdline or any(
                text in os.readlink(fd) for fd in (entry / "fd").iterdir()
            )
        except OSError:
            continue
        if named:
            found.append(f"{entry.name}: {cmdline[:120]}")
    return found
