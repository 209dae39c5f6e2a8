"""Overhead of Rerun logging (--record) on a closed-loop run.

    python benchmarks/bench_rerun.py [SCENARIO] [duration_s] [repeats]

Runs the scenario alternately without and with a RerunObserver writing an .rrd
(defaults: paper-drift, 20 s, 2 repeats each) and reports the best wall time of
each, the CPU time of the process (all threads: rerun encodes and writes in
background threads, and CPU time is less disturbed by other load on a shared
machine than wall time) and the time spent inside the observer's hooks. The
issue's limit is +30 % of the run's wall time.
"""

from __future__ import annotations

import os
import resource
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RERUN_ANALYTICS", "0")

from drift_testbed import rerun_log  # noqa: E402
from drift_testbed.drift_run import run_drift  # noqa: E402
from drift_testbed.scenario import load  # noqa: E402


def _cpu_s() -> float:
    """CPU time of this process, all threads (rerun encodes and writes in its own)."""
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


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
    plain, logged, hooks, cpu_plain, cpu_logged, size = [], [], [], [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            c0, t0 = _cpu_s(), time.perf_counter()
            run_drift(scenario)
            plain.append(time.perf_counter() - t0)
            cpu_plain.append(_cpu_s() - c0)
            path = Path(tmp) / f"bench{i}.rrd"
            c0, t0 = _cpu_s(), time.perf_counter()
            obs = _Timed(rerun_log.make_observer(record=path))
            run_drift(scenario, observer=obs)
            logged.append(time.perf_counter() - t0)
            cpu_logged.append(_cpu_s() - c0)
            hooks.append(obs.seconds)
            size = path.stat().st_size
    base, with_rr, hook = min(plain), min(logged), min(hooks)
    cpu0, cpu1 = min(cpu_plain), min(cpu_logged)
    print(f"scenario {name}, {duration:g} s simulated, best of {repeats} (limit: +30 %)")
    print(f"wall without logging  {base:7.2f} s   runs {', '.join(f'{x:.2f}' for x in plain)}")
    print(f"wall with --record    {with_rr:7.2f} s   runs {', '.join(f'{x:.2f}' for x in logged)}"
          f"  ({100 * (with_rr / base - 1):+.1f} %)")
    print(f"CPU without logging   {cpu0:7.2f} s")
    print(f"CPU with --record     {cpu1:7.2f} s  ({100 * (cpu1 / cpu0 - 1):+.1f} %, all threads)")
    print(f"inside observer hooks {hook:7.2f} s  ({100 * hook / base:+.1f} % of the plain wall)")
    print(f"recording size        {size / 1e6:7.2f} MB")


if __name__ == "__main__":
    main()
