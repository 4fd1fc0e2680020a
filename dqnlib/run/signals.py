"""Ctrl-C (SIGINT) and SIGTERM ending a command cleanly: ``StopSignals`` turns either into an
``Interrupted`` exception, raised at once or, while a loop has asked for it, at the end of the
loop's current step; once one is raised, later signals are ignored, so the cleanup that
follows (logs, a checkpoint, stopping Ray) runs to its end."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM ended the command (a ``KeyboardInterrupt``, so code that handles
    Ctrl-C handles SIGTERM too).

    Args:
        signum: The signal's number.
        step: The env step of the trainer's loop when it stopped there, its state whole
            (a checkpoint may be taken); None: raised wherever the signal landed.
    """

    def __init__(self, signum: int, step: int | None = None) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.step = step

    @property
    def name(self) -> str:
        """The signal's name, e.g. "SIGINT"."""
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        """128 + the signal's number, as a shell reports a process the signal ended."""
        return 128 + self.signum


class StopSignals:
    """While entered (on the main thread), SIGINT and SIGTERM raise ``Interrupted`` at once,
    or, after ``defer(request)``, call ``request(signum)`` for a loop to stop at its next
    safe point (a second signal then raises at once). After ``ignore()``, or once one was
    raised, signals are ignored. Leaving restores the handlers found on entering; a signal
    ignored on entering (SIGINT of a process started in the background or under nohup)
    stays ignored, and off the main thread nothing changes."""

    def __init__(self) -> None:
        self._previous: dict[int, Any] = {}
        self._request: Callable[[int], None] | None = None
        self._ignoring = False

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            found = {s: signal.getsignal(s) for s in SIGNALS}
            self._previous = {s: h for s, h in found.items() if h is not signal.SIG_IGN}
            for signum in self._previous:
                signal.signal(signum, self._handle)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}

    def defer(self, request: Callable[[int], None]) -> None:
        """Hand the next signal to ``request`` instead of raising.

        Args:
            request: Called with the signal's number (e.g. ``Trainer.interrupt``).
        """
        self._request = request

    def ignore(self) -> None:
        """Ignore every later signal (what follows must finish)."""
        self._ignoring = True

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self._ignoring:
            return
        request, self._request = self._request, None
        if request is not None:
            request(signum)
            return
        self._ignoring = True
        raise Interrupted(signum)
