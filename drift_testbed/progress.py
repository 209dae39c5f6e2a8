"""Progress shown on stderr: a rewritten line on a terminal, sparse lines otherwise."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, label: str, enabled: bool = True, step: float = 0.1):
        self.label = label
        self.enabled = enabled
        self._tty = sys.stderr.isatty()
        self._next = 0.0
        self._step = step
        self._t0 = time.perf_counter()

    def __call__(self, fraction: float, detail: str = "") -> None:
        if not self.enabled:
            return
        fraction = min(max(fraction, 0.0), 1.0)
        if not self._tty and fraction < self._next:
            return
        self._next = fraction + self._step
        elapsed = time.perf_counter() - self._t0
        line = f"{self.label}: {100 * fraction:5.1f}%  {elapsed:6.1f} s  {detail}"
        if self._tty:
            sys.stderr.write("\r" + line[:100].ljust(100))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def done(self, message: str = "done") -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self._t0
        end = "\n" if self._tty else ""
        sys.stderr.write(f"{end}{self.label}: {message} in {elapsed:.1f} s\n")
        sys.stderr.flush()
