"""Robustness sweeps: many drift runs of one scenario with perturbed plants.

A sweep is a list of runs, each = the scenario + overrides + a seed. Runs are
planned in the parent (grid or seeded Monte-Carlo), executed by a local
process pool or a Dask distributed cluster through the same pure function
`execute_run(task) -> dict`, and written by the parent into DIR/runs/<id>/.
Because the task carries the scenario *text* (not a path) and the worker
returns the files as bytes, a remote cluster needs no shared file system, and
a local and a Dask run of the same sweep produce the same rows.

Success of a run: its scenario task's verdict (drift_testbed.tasks).

Determinism: a run depends only on (scenario text, overrides, seed); the
MuJoCo plant and the NMPC are deterministic and the noise comes from the
seed. Timing metrics (wall_time_s, real_time_factor, solve times) naturally
differ between executions and are excluded from comparisons
(DETERMINISTIC_COLUMNS).
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Callable
from pathlib import Path

from controller.errors import ConfigError
from drift_testbed.config import read_text_file
from drift_testbed.folder_lock import lock_output_folder
from drift_testbed.outputs import OutputError, describe_os_error, write_json
from drift_testbed.sweep import oracle as oracle_mod
from drift_testbed.sweep.execute import (
    build_scenario,
    dask_results,
    local_results,
    plan_scenario,
    recording_available,
    run_task,
)
from drift_testbed.sweep.plan import Vary, expand_all, plan_runs
from drift_testbed.sweep.plots import sweep_figures
from drift_testbed.sweep.store import collect_rows, scan_store, store_run, write_results_csv
from drift_testbed.sweep.summary import summarise

# --- the sweep -----------------------------------------------------------------------------

@dataclasses.dataclass
class SweepOutcome:
    rows: list[dict]
    executed: int
    skipped: int
    lost: list[str]
    interrupted: bool
    summary: dict
    #: stored runs that were damaged (files cut, emptied, not parsing) and so rerun
    rerun_damaged: list[str] = dataclasses.field(default_factory=list)


def run_sweep(scenario_path: Path, varies: list[Vary], out: Path, *,
              base_overrides: list[str] | None = None, samples: int | None = None,
              seed: int | None = None, workers: int | None = None,
              scheduler: str | None = None, plots: bool = True, sweep_plots: bool = True,
              record_failures: bool = False, plant: str | None = None, oracle: bool = False,
              progress: Callable[[float, str], None] | None = None) -> SweepOutcome:
    """Plan, execute (resuming: finished runs in out/runs are reused), collect, summarise.
    `plant` runs the scenario on another registered plant (as `run --plant`); `oracle`
    runs each failed draw again with the model told the truth and classes the failure
    (drift_testbed.sweep.oracle)."""
    base_overrides = list(base_overrides or [])
    text = read_text_file(scenario_path, "scenario file")
    source = str(scenario_path)
    nominal = build_scenario(text, source, base_overrides, plant)
    if nominal.kind != "drift":
        raise ConfigError(f"{scenario_path}: sweeps need kind = 'drift', got {nominal.kind!r}")
    plans = plan_runs(text, nominal.plant_spec, varies, base_overrides, samples, seed, nominal.seed)
    # Every run's scenario is built once here, so a bad key or value stops the sweep
    # before any work (exit 2), not in a worker minutes later; the first run's plant is
    # built too (a model that does not compile is then one line, not N failed runs).
    scenarios = [plan_scenario(p, text, source, plant) for p in plans]
    if scenarios:
        scenarios[0].build_plant()
    if record_failures and not recording_available():
        print("drift-testbed sweep: warning: --record-failures ignored: Rerun logging "
              "(drift_testbed.viz.rerun) is not available", file=sys.stderr)
        record_failures = False

    with lock_output_folder(out, "sweep"):  # one writer per folder, for the whole sweep
        return _execute_sweep(out, plans, text, source, nominal, varies, base_overrides,
                              samples=samples, seed=seed, workers=workers,
                              scheduler=scheduler, plots=plots, sweep_plots=sweep_plots,
                              record_failures=record_failures, plant=plant, oracle=oracle,
                              progress=progress)


def _execute_sweep(out: Path, plans, text: str, source: str, nominal, varies, base_overrides,
                   *, samples, seed, workers, scheduler, plots, sweep_plots, record_failures,
                   plant, oracle, progress) -> SweepOutcome:
    spec_of_plant = nominal.plant_spec
    runs_dir = out / "runs"
    try:
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(runs_dir, describe_os_error(exc), "nothing") from exc
    spec = {"scenario": source, "scenario_name": nominal.name,
            "plant": nominal.plant_name, "vary": [dataclasses.asdict(v) for v in varies],
            "set": base_overrides, "samples": samples, "seed": seed,
            "task": nominal.task.id,
            "thresholds": dataclasses.asdict(nominal.task.thresholds),
            "runs": len(plans)}
    write_json(out / "sweep.json", spec)

    scan = scan_store(runs_dir, plans)
    if scan.damaged:
        print(f"drift-testbed sweep: {scan.damaged_text()}", file=sys.stderr)
    done = set(scan.reusable)
    todo = [p for p in plans if p.run_id not in done]
    by_id = {p.run_id: p for p in plans}
    tasks = [run_task(p, text, source, plant, plots=plots, record=record_failures)
             for p in todo]
    finished = len(done)
    failed = sum(not scan.reusable[i].record["success"] for i in done)

    def report(detail: str) -> None:
        if progress is not None:
            progress(finished / max(len(plans), 1),
                     f"{finished}/{len(plans)} runs, {failed} failed{detail}")

    report(f", {len(done)} already done" if done else "")

    def stored(res: dict) -> None:
        nonlocal finished, failed
        finished += 1
        failed += not res["success"]
        report("")

    def kept() -> str:
        return (f"{finished} of {len(plans)} runs, each complete, in {runs_dir} (run the "
                "same command again to continue)")

    try:
        lost, interrupted = execute_tasks(tasks, by_id, runs_dir, workers=workers,
                                          scheduler=scheduler, on_stored=stored)
        rows = collect_rows(out, plans)
        extra: list[str] = []
        attribution = None
        if oracle and not interrupted:
            told = oracle_mod.oracle_plans(plans, rows, text, spec_of_plant, nominal.vehicle)
            for p in told:  # a bad oracle override is one line before any oracle work
                plan_scenario(p, text, source, plant)
            told_scan = scan_store(runs_dir, told)
            left = [p for p in told if p.run_id not in told_scan.reusable]
            report(f", {len(left)} oracle runs" if left else "")
            more_lost, interrupted = execute_tasks(
                [run_task(p, text, source, plant) for p in left],
                {p.run_id: p for p in told}, runs_dir, workers=workers,
                scheduler=scheduler)
            lost += more_lost
            oracle_mod.attribute(rows, plans, told, collect_rows(out, told))
            attribution = oracle_mod.summary(rows)
            extra = ["oracle_success", "failure_class"]
    except OutputError as exc:
        raise exc.with_kept(kept()) from None
    names = [v.name for v in expand_all(varies, spec_of_plant)]
    write_results_csv(out / "results.csv", rows, names, extra)
    summary = summarise(rows, names, len(plans), nominal.task)
    if attribution is not None:
        summary["attribution"] = attribution
    write_json(out / "summary.json", summary)
    if sweep_plots and rows:
        sweep_figures(out, rows, names, nominal.task)
    return SweepOutcome(rows, finished - len(done), len(done), lost, interrupted, summary,
                        [rid for rid, _ in scan.damaged])


def execute_tasks(tasks: list[dict], plans_by_id: dict, runs_dir: Path, *,
                  workers: int | None = None, scheduler: str | None = None,
                  on_stored: Callable[[dict], None] | None = None) -> tuple[list[str], bool]:
    """Execute tasks (execute_run on local processes or a Dask cluster) and store each
    finished run in runs_dir/<id>/ as it comes; returns (lost runs, interrupted). Ctrl-C
    keeps what finished. Sweeps and populations (drift_testbed.experiments.population)
    share it."""
    lost: list[str] = []
    interrupted = False
    if not tasks:
        return lost, interrupted
    n_workers = workers or _cpu_count()
    results = (dask_results(tasks, scheduler) if scheduler
               else local_results(tasks, min(n_workers, len(tasks))))
    try:
        for res in results:
            if res.get("interrupted"):
                interrupted = True
                continue
            if "lost" in res:
                lost.append(f"{res['run_id']}: {res['lost']}")
                continue
            store_run(runs_dir, plans_by_id[res["run_id"]], res)
            if on_stored is not None:
                on_stored(res)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if hasattr(results, "close"):
            results.close()
    return lost, interrupted


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
