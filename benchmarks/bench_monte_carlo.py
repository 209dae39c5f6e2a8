"""Monte-Carlo throughput: runs per minute of paper-drift on MuJoCo, 2 local workers,
no run figures (what `drift-testbed sweep paper-drift --samples N --seed 1 --vary all
--workers 2` costs), and the projection for 1000 draws (goal: <= 15 min).

    python benchmarks/bench_monte_carlo.py [draws] [workers]     (default: 24 2)

A whole run_sweep into a fresh folder: pool start-up, each run's NMPC build (the
compiled libraries are cached), the run, its files. Draws that spin end early, so the
rate depends on the draws: the same seed (1) is used every time. The 1-minute load
average is printed: on a machine shared with other work, 2 workers get less than 2
cores and the rate says so; the CPU seconds per run give the rate on free cores
(`runs_per_min_on_free_cores`). Those include the workers' start (imports, the first
NMPC and plant builds: ~1-2 CPU s each, a fifth of a run with 8 draws), which 1000
draws do not pay per draw: `warm_cpu_s_per_run` is the same draws run one after the
other by execute_run in this process after a warm-up run, and
`projected_1000_draws_min_on_free_cores_warm` the projection from it.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

from drift_testbed.scenario import resolve
from drift_testbed.sweep import parse_vary, run_sweep
from drift_testbed.sweep.execute import build_scenario, execute_run
from drift_testbed.sweep.plan import plan_runs


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def monte_carlo_rate(draws: int, workers: int) -> dict:
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="drift-testbed-mc-") as tmp:
        cpu0, t0 = _children_cpu_s(), time.perf_counter()
        res = run_sweep(resolve("paper-drift"), [parse_vary("all")], Path(tmp),
                        samples=draws, seed=1, workers=workers, plots=False,
                        sweep_plots=False)
        wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if res.executed != draws or res.lost:
        raise SystemExit(f"sweep incomplete: {res.executed}/{draws} runs, lost {res.lost}")
    per_min = 60.0 * draws / wall
    # on a shared machine the workers get less than `workers` cores: the CPU seconds a run
    # costs give the rate they would have on free cores (process start and pool overhead
    # in the parent are not in it: small against a 46 s run)
    free_per_min = 60.0 * workers / (cpu / draws)
    return {"draws": draws, "workers": workers, "wall_s": wall, "runs_per_min": per_min,
            "projected_1000_draws_min": 1000.0 / per_min,
            "worker_cpu_s_per_run": cpu / draws, "cores_used": cpu / wall,
            "runs_per_min_on_free_cores": free_per_min,
            "projected_1000_draws_min_on_free_cores": 1000.0 / free_per_min,
            "successes": res.summary["successes"],
            "load_average_1min": [load0, os.getloadavg()[0]]}


def warm_cpu_per_draw(draws: int) -> float:
    """Mean CPU seconds of the sweep's draws run by execute_run in this process, after a
    2 s warm-up run (the compiled libraries loaded, the imports done)."""
    path = resolve("paper-drift")
    text = path.read_text()
    nominal = build_scenario(text, str(path), [], None)
    plans = plan_runs(text, nominal.plant_spec, [parse_vary("all")], [], draws, 1,
                      nominal.seed)
    tasks = [{"run_id": p.run_id, "scenario_text": text, "scenario_source": str(path),
              "overrides": list(p.overrides), "plant": None, "plots": False,
              "record": False} for p in plans]
    execute_run({**tasks[0], "overrides": [*tasks[0]["overrides"], "duration_s=2"]})
    t0 = time.process_time()
    for task in tasks:
        execute_run(task)
    return (time.process_time() - t0) / draws


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 24
    w = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    out = monte_carlo_rate(n, w)
    warm = warm_cpu_per_draw(n)
    out.update(warm_cpu_s_per_run=warm,
               projected_1000_draws_min_on_free_cores_warm=1000.0 * warm / w / 60.0)
    print(json.dumps(out, indent=1))
