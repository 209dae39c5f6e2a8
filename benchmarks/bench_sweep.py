"""Sweep throughput with 1 and 2 local workers (goal: 2 workers >= 1.7x one worker).

    python benchmarks/bench_sweep.py [runs_per_sweep] [repeats] [duration_s]

Each measurement is a whole `run_sweep` of `runs_per_sweep` runs of the CI drift
scenario (tests/data/short-drift.toml, cut to duration_s) into a fresh folder,
so it includes what a user pays: pool start-up, per-run NMPC build (JIT), the run,
writing the files. Configurations alternate (1, 2, 1, 2, ...) so a change in
the machine's load hits both; the medians over `repeats` and their ratio are
printed. Runs per sweep is even, so 2 workers are never left with one straggler.
The 1-minute load average is printed with each measurement: on a machine whose
cores are busy with other work, 2 workers cannot reach 2x and the ratio says
more about the neighbours than about the sweep.
"""

from __future__ import annotations

import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

from drift_testbed.sweep import parse_vary, run_sweep

SCENARIO = Path(__file__).parent.parent / "tests" / "data" / "short-drift.toml"


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)  # the pool's workers (and their gcc)
    return r.ru_utime + r.ru_stime


def sweep_seconds(workers: int, runs: int, duration_s: float) -> tuple[float, float]:
    """(wall seconds, worker CPU seconds) of one sweep."""
    values = ",".join(f"{0.9 + 0.2 * i / max(runs - 1, 1):.4f}" for i in range(runs))
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, t0 = _children_cpu_s(), time.perf_counter()
        res = run_sweep(SCENARIO, [parse_vary(f"friction={values}")], Path(tmp),
                        base_overrides=[f"duration_s={duration_s}"], workers=workers,
                        plots=False, sweep_plots=False)
        elapsed, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if res.executed != runs or res.lost:
        raise SystemExit(f"sweep incomplete: {res.executed}/{runs} runs, lost {res.lost}")
    return elapsed, cpu


if __name__ == "__main__":
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    duration = float(sys.argv[3]) if len(sys.argv) > 3 else 8.0
    runs += runs % 2
    times: dict[int, list[float]] = {1: [], 2: []}
    for rep in range(repeats):
        for workers in (1, 2):
            t, cpu = sweep_seconds(workers, runs, duration)
            times[workers].append(t)
            # cores the workers actually got: ~workers on an idle machine, less when
            # other processes compete (then the wall-clock ratio cannot reach 2)
            print(f"repeat {rep + 1}/{repeats}: {workers} worker(s): {runs} runs in {t:.1f} s "
                  f"= {60 * runs / t:.1f} runs/min, worker CPU {cpu / runs:.1f} s/run, "
                  f"{cpu / t:.2f} cores used (load average {os.getloadavg()[0]:.1f} "
                  f"on {os.cpu_count()} cores)", flush=True)
    med = {w: statistics.median(ts) for w, ts in times.items()}
    ratio = med[1] / med[2]
    print(f"median 1 worker : {med[1]:.1f} s ({60 * runs / med[1]:.1f} runs/min)")
    print(f"median 2 workers: {med[2]:.1f} s ({60 * runs / med[2]:.1f} runs/min)")
    print(f"speed-up 2 vs 1 workers: {ratio:.2f}x (goal >= 1.7)")
