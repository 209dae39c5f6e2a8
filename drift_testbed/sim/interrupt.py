"""Ctrl-C as a flag that a simulation loop polls once per sample.

A KeyboardInterrupt raised while the loop is inside CasADi can be swallowed
there (CasADi checks for pending signals in its C code), so a run would not
stop. Setting a flag in the handler and raising from the loop's own code is
reliable. Installed only in the main thread and only over Python's default
handler, so a caller that ignores SIGINT keeps ignoring it.
"""

from __future__ import annotations

import signal
import threading

# the flags of the loops running now: code that waits outside a loop's sample (the
# real-time pacer's sleep) asks interrupt_requested(), as its sleep is not cut short by
# a handler that only sets a flag
_ACTIVE: list[SigintFlag] = []


def interrupt_requested() -> bool:
    """Whether Ctrl-C was pressed during a running loop (see SigintFlag)."""
    return any(flag.requested for flag in _ACTIVE)


class SigintFlag:
    def __init__(self):
        self.requested = False
        self._previous = None

    def _handle(self, signum, frame) -> None:
        self.requested = True

    def __enter__(self) -> SigintFlag:
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._previous = signal.signal(signal.SIGINT, self._handle)
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc) -> None:
        if self in _ACTIVE:
            _ACTIVE.remove(self)
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
