"""Ctrl-C and SIGTERM as a flag that a simulation loop polls once per sample.

A KeyboardInterrupt raised while the loop is inside CasADi can be swallowed
there (CasADi checks for pending signals in its C code), so a run would not
stop. Setting a flag in the handler and raising from the loop's own code is
reliable. Installed only in the main thread and only over the default handlers
(Python's for SIGINT; for SIGTERM the command line's, raise_interrupt), so a caller
that ignores a signal keeps ignoring it, and a program that runs simulations keeps
SIGTERM ending it.

SIGTERM (what `timeout`, a batch scheduler or `kill` send) is handled like Ctrl-C:
the run ends as `interrupted` and what was written is kept; the command exits with
128 + the signal's number (130 for Ctrl-C, 143 for SIGTERM, README "Exit codes").
While a run folder is written, the first signal is held until the files are finished
(deferred_interrupts), a second one stops at once.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

# the flags of the loops running now: code that waits outside a loop's sample (the
# real-time pacer's sleep) asks interrupt_requested(), as its sleep is not cut short by
# a handler that only sets a flag
_ACTIVE: list[SigintFlag] = []
SIGNALS = (signal.SIGINT, signal.SIGTERM)
# the last SIGINT / SIGTERM one of our handlers received (None: none yet)
_received: int | None = None


def reset() -> None:
    """Forget a signal received before (drift_testbed.cli.main, once per command)."""
    global _received
    _received = None


def _record(signum: int) -> None:
    global _received
    _received = signum


def last_signal() -> int | None:
    """The last SIGINT / SIGTERM one of our handlers received this command (None: none)."""
    return _received


def exit_code() -> int:
    """The exit code of an interrupted command: 128 + the signal (130 when unknown)."""
    return 128 + int(_received or signal.SIGINT)


def interrupt_text() -> str:
    """What interrupted the run, for its `interrupted` event."""
    if _received == signal.SIGTERM:
        return "interrupted by SIGTERM"
    return "interrupted by the user"


def interrupt_requested() -> bool:
    """Whether Ctrl-C or SIGTERM came during a running loop (see SigintFlag)."""
    return any(flag.requested for flag in _ACTIVE)


def raise_interrupt(signum, frame) -> None:
    """SIGTERM handler of the command line: like Ctrl-C outside a loop."""
    _record(signum)
    raise KeyboardInterrupt


def _ours_to_take(signum: int, handler) -> bool:
    if signum == signal.SIGINT:
        return handler is signal.default_int_handler
    # SIGTERM only where the command line asked for it (drift_testbed.cli): a program that
    # calls run_closed_loop keeps SIGTERM's default, ending the process
    return handler is raise_interrupt


@contextlib.contextmanager
def _handlers(handle):
    """`handle` for SIGINT and SIGTERM while the block runs (main thread, default handlers
    only), the previous handlers after it."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for signum in SIGNALS:
            current = signal.getsignal(signum)
            if _ours_to_take(signum, current):
                previous[signum] = signal.signal(signum, handle)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


class SigintFlag:
    """Ctrl-C or SIGTERM sets `requested` (and `signum`) instead of raising."""

    def __init__(self):
        self.requested = False
        self.signum: int | None = None
        self._block = None

    def _handle(self, signum, frame) -> None:
        self.requested = True
        self.signum = signum
        _record(signum)

    def __enter__(self) -> SigintFlag:
        self._block = _handlers(self._handle)
        self._block.__enter__()
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc) -> None:
        if self in _ACTIVE:
            _ACTIVE.remove(self)
        if self._block is not None:
            self._block.__exit__(None, None, None)
            self._block = None


@contextlib.contextmanager
def deferred_interrupts(what: str):
    """Finish writing `what` before stopping: the first Ctrl-C / SIGTERM in the block is
    held (and said), then raised as KeyboardInterrupt once the block has ended; a second
    one raises at once (the writer keeps what was complete and marks the rest missing)."""
    pending: list[int] = []

    def handle(signum, frame) -> None:
        _record(signum)
        if pending:
            raise KeyboardInterrupt(f"a second interrupt while writing {what}: stopped at once")
        pending.append(signum)
        print(f"drift-testbed: finishing writing {what} (interrupt again to stop now)",
              file=sys.stderr, flush=True)

    with _handlers(handle):
        yield
    if pending:
        raise KeyboardInterrupt(f"{what} was finished first")
