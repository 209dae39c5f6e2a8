"""Overhead of Rerun logging (--record) on a closed-loop run.

    python benchmarks/bench_rerun.py [SCENARIO] [duration_s] [repeats]

Runs the scenario alternately without and with a RerunObserver writing an .rrd
(defaults: paper-drift, 20 s, 2 repeats each) and reports the best wall time of
each, the CPU time of the process (all threads: rerun encodes and writes in
background threads, and CPU time is less disturbed by other load on a shared
machine than wall time) and the time spent inside the observer's hooks. The
target is at most +30 % of the run's wall time. The observer compacts the file when it
closes it (`rerun rrd optimize`, inside on_end, so inside the loop wall time); the size
as streamed and the compaction time are reported separately.
"""

from __future__ import annotations

import os
import resource
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RERUN_ANALYTICS", "0")

from drift_testbed.runs.drift import run_drift  # noqa: E402
from drift_testbed.scenario import load  # noqa: E402
from drift_testbed.viz.rerun.observer import make_observer  # noqa: E402


def _cpu_s() -> float:
    """CPU time of this process, all threads (rerun encodes and writes in its own), and of
    its finished children (the `rerun rrd optimize` that compacts the file)."""
    u = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime + c.ru_utime + c.ru_stime


class _Timed:
    """Wraps an observer and sums the wall time of its hooks."""

    def __init__(self, inner):
        self.inner, self.seconds = inner, 0.0

    def __getattr__(self, name):
        method = getattr(self.inner, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        return timed


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "paper-drift"
    duration = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 2
    scenario = load(name, [f"duration_s={duration}"])
    run_drift(load(name, ["duration_s=1.0"]))  # warm-up: JIT build, caches
    runs = {"plain": [], "logged": []}  # (call wall, loop wall, CPU, hook seconds)
    size = 0
    compaction = None
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            for kind in runs:
                obs = None
                if kind == "logged":
                    path = Path(tmp) / f"bench{i}.rrd"
                    obs = _Timed(make_observer(record=path))
                c0, t0 = _cpu_s(), time.perf_counter()
                result = run_drift(scenario, observer=obs)
                runs[kind].append((time.perf_counter() - t0, result.metrics["wall_time_s"],
                                   _cpu_s() - c0, obs.seconds if obs else 0.0))
                if obs:
                    size = path.stat().st_size
                    compaction = getattr(obs.inner, "compaction", None)
    best = {k: [min(v[j] for v in runs[k]) for j in range(4)] for k in runs}
    (call0, loop0, cpu0, _), (call1, loop1, cpu1, hook) = best["plain"], best["logged"]
    print(f"scenario {name}, {duration:g} s simulated, best of {repeats}; limit +30 %")
    print("                        plain   --record")
    print(f"loop wall [s]         {loop0:7.2f}  {loop1:7.2f}  ({100 * (loop1 / loop0 - 1):+.1f} %)"
          "  the closed loop only (metrics wall_time_s)")
    print(f"call wall [s]         {call0:7.2f}  {call1:7.2f}  ({100 * (call1 / call0 - 1):+.1f} %)"
          "  with set-up (NMPC JIT build, plant, observer start)")
    print(f"CPU, + children [s]   {cpu0:7.2f}  {cpu1:7.2f}  ({100 * (cpu1 / cpu0 - 1):+.1f} %)")
    print(f"observer hooks [s]             {hook:7.2f}  ({100 * hook / loop0:.1f} % of the plain "
          "loop)")
    for kind, values in runs.items():
        print(f"{kind} loop walls: {', '.join(f'{v[1]:.2f}' for v in values)}")
    print(f"recording size {size / 1e6:.2f} MB")
    if compaction:
        print(f"  as streamed {compaction['before'] / 1e6:.2f} MB, compacted in "
              f"{compaction['seconds']:.2f} s (part of the logged loop wall)"
              + (f", error: {compaction['error']}" if compaction["error"] else ""))


if __name__ == "__main__":
    main()
