"""numpy's scalar semantics on Python floats, for the per-sample arithmetic of the
controller: a numpy call on a 2-vector costs 1-5 us of Python where the same operations
on floats cost ~0.1 us, and these give numpy's bits (tests/test_fast_paths.py)."""

from __future__ import annotations

import ctypes
import ctypes.util

# C's hypot, which np.hypot calls: CPython's math.hypot rounds differently on ~0.4 % of
# inputs (docs/performance.md), so the floats would drift from the numpy formula
_libm = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
_libm.hypot.restype = ctypes.c_double
_libm.hypot.argtypes = [ctypes.c_double, ctypes.c_double]
c_hypot = _libm.hypot


def clip(x: float, lo: float, hi: float) -> float:
    """np.clip(x, lo, hi) of a float: NaN passes through, and a tie (0.0 against -0.0)
    keeps x, as numpy's max(x, lo) then min(., hi) do (Python's max keeps its first
    argument, which would return the bound)."""
    if x != x:
        return x
    x = lo if lo > x else x
    return hi if hi < x else x


def hypot(x: float, y: float) -> float:
    """float(np.hypot(x, y))."""
    return c_hypot(x, y)

