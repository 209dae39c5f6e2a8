"""Small summary statistics used in metrics and benchmarks."""

from __future__ import annotations

import numpy as np


def timing_summary(values_ms) -> dict:
    """{min, median, p99, max} in ms of a sequence (NaN ignored); empty -> nulls."""
    v = np.asarray(values_ms, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"min": None, "median": None, "p99": None, "max": None}
    return {"min": float(v.min()), "median": float(np.median(v)),
            "p99": float(np.percentile(v, 99)), "max": float(v.max())}
