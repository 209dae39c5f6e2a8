"""Paper Sec. IV-A: NMPC always on, fixed references, several initial states.

Each run starts the plant at an initial velocity-form state
[V, beta, r, delta_c, tau_c] and lets the NMPC (FixedReferenceNmpc) drive it
through the same closed loop as drift runs. A run has converged at the first
time from which |V - V_ref|, |beta - beta_ref| and |r - r_eq| stay inside the
scenario's tolerances until the end of the run.
"""

from __future__ import annotations

import csv
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from controller.equilibrium import drift_equilibrium
from controller.errors import ConfigError
from controller.nmpc import RtiNmpc
from drift_testbed.controllers.fixed_reference import FixedReferenceNmpc
from drift_testbed.events import Termination
from drift_testbed.folder_lock import lock_output_folder
from drift_testbed.outputs import json_text
from drift_testbed.plants.api import PlanarState
from drift_testbed.run_folder import RunFolderWriter
from drift_testbed.scenario import Scenario
from drift_testbed.sim import interrupt
from drift_testbed.sim.loop import run_closed_loop
from drift_testbed.sim.observer import RunInfo
from drift_testbed.sim.recorder import Recorder
from drift_testbed.stats import timing_summary
from drift_testbed.tasks.metrics import nmpc_summary


@dataclasses.dataclass
class ConvergenceRun:
    name: str
    initial_state: list[float]
    recorder: Recorder
    final_state: list[float]
    converged: bool
    time_to_converge_s: float | None
    termination: Termination
    plant_label: str
    error: str | None = None


def run_one(scenario: Scenario, nmpc: RtiNmpc, name: str, x0, equilibrium,
            observer=None, progress=None) -> ConvergenceRun:
    conv = scenario.convergence
    vp = scenario.vehicle
    x0 = np.asarray(x0, dtype=float)
    plant = scenario.build_plant()
    plant.reset(PlanarState(speed_mps=x0[0], sideslip_rad=x0[1], yaw_rate_radps=x0[2],
                            road_wheel_angle_rad=vp.steering_ratio * x0[3]))
    ref = (conv.speed_ref_mps, conv.sideslip_ref_rad)
    controller = FixedReferenceNmpc(nmpc, ref, x0[3], x0[4])
    info = RunInfo(f"{scenario.name}: {name}", controller.sample_time_s, plant.label, "nmpc")
    task = scenario.task
    loop = run_closed_loop(
        plant, controller, scenario.duration_s, task=task,
        score=lambda res: task.score_run(name, res, ref, equilibrium.yaw_rate_radps),
        observer=observer, info=info, progress=progress)
    rec = loop.recorder
    ok = loop.termination is Termination.COMPLETED
    error = None if ok else next((e.text for e in reversed(loop.events)), loop.termination.value)
    ttc = loop.metrics["time_to_converge_s"]
    final = [float(rec.column(c)[-1]) for c in
             ("speed_mps", "sideslip_rad", "yaw_rate_radps", "applied_steer_rad",
              "applied_throttle_pct")]
    converged = loop.metrics["verdict"]["passed"]
    return ConvergenceRun(name, x0.tolist(), rec, final, converged, ttc, loop.termination,
                          plant.label, error)


def run_convergence(scenario: Scenario, runs: list, progress=None,
                    observer_factory=None) -> dict:
    """Run every initial state, appending to `runs` (kept if interrupted); return metrics.
    observer_factory(index, name) gives each run its own observer (or None)."""
    conv = scenario.convergence
    try:
        eq = drift_equilibrium(conv.speed_ref_mps, conv.sideslip_ref_rad, scenario.vehicle)
    except ConfigError as exc:
        raise ConfigError(f"{scenario.source}: convergence.speed_ref_mps / sideslip_ref_rad: "
                          f"{exc} (for this [vehicle])") from None
    nmpc = RtiNmpc(scenario.nmpc, scenario.vehicle)
    t0 = time.perf_counter()
    for i, (name, x0) in enumerate(zip(conv.initial_state_names, conv.initial_states,
                                       strict=True)):
        def sub(frac, detail="", i=i, name=name):
            if progress:
                progress((i + frac) / len(conv.initial_states), name)
        obs = observer_factory(i, name) if observer_factory else None
        run = run_one(scenario, nmpc, name, x0, eq, obs, sub)
        runs.append(run)
        if run.termination is Termination.INTERRUPTED:
            break
    return scenario.task.score(scenario, convergence_metrics(scenario, runs, eq,
                                                             time.perf_counter() - t0))


def convergence_metrics(scenario: Scenario, runs: list, eq, wall: float) -> dict:
    conv = scenario.convergence
    ts = scenario.nmpc.sample_time_s
    sim = sum(float(r.recorder.column("time_s")[-1]) + ts for r in runs if r.recorder.rows)
    interrupted = any(r.termination is Termination.INTERRUPTED for r in runs)
    solver = [nmpc_summary(r.recorder, ts) for r in runs]
    return {
        "scenario": scenario.name,
        "kind": scenario.kind,
        "plant": runs[0].plant_label if runs else scenario.plant_name,
        "termination": (Termination.INTERRUPTED if interrupted else Termination.COMPLETED).value,
        "sim_duration_s": sim,
        "wall_time_s": wall,
        "real_time_factor": sim / wall if wall > 0 else None,
        "reference": {"speed_mps": conv.speed_ref_mps, "sideslip_rad": conv.sideslip_ref_rad},
        "equilibrium": eq.to_json(),
        "initial_states": len(conv.initial_states),
        "all_converged": bool(runs) and len(runs) == len(conv.initial_states)
        and all(r.converged for r in runs),
        "runs": [{
            "name": r.name, "initial_state": r.initial_state, "final_state": r.final_state,
            "converged": r.converged, "time_to_converge_s": r.time_to_converge_s,
            "termination": r.termination.value, "error": r.error,
        } for r in runs],
        "nmpc": {
            "solves": sum(s["solves"] for s in solver),
            "qp_failures": sum(s["qp_failures"] for s in solver),
            "successful_solves": sum(s["successful_solves"] for s in solver),
            "solve_time_ms": timing_summary(np.concatenate(
                [r.recorder.column("solve_time_ms") for r in runs] or [[]])),
        },
        "horizon_steps": scenario.nmpc.horizon_steps,
    }


def write_convergence_outputs(out: Path, scenario, runs, metrics: dict,
                              plots: bool = True) -> list[Path]:
    """metrics.json, timeseries.csv (one block per initial state) and (unless
    plots=False) convergence.png, as a complete run folder (drift_testbed.run_folder)."""
    with RunFolderWriter(out, "convergence") as w:
        w.write_bytes("metrics.json", json_text(metrics).encode())
        with w.file("timeseries.csv") as path, open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["run"] + (runs[0].recorder.columns if runs else []))
            for r in runs:
                r.recorder.write_rows(writer, lead=[r.name])
        if runs and plots:
            # imported here: matplotlib costs 0.6-3 s (drift_testbed.viz.pyplot), which
            # --no-plots runs never pay
            from drift_testbed.viz.plots import convergence_figure

            with w.file("convergence.png") as path:
                convergence_figure(runs, metrics["equilibrium"], path,
                                   scenario.vehicle.steering_ratio)
        w.finish(termination=metrics["termination"])
    return [out / name for name in w.staged]


def run_convergence_scenario(scenario: Scenario, out: Path, progress=None,
                             observer_factory=None, plots: bool = True) -> int:
    """`drift-testbed run` for kind = "convergence"; returns the exit code."""
    runs: list = []
    with lock_output_folder(out, "run"):
        metrics = run_convergence(scenario, runs, progress, observer_factory)
        write_convergence_outputs(out, scenario, runs, metrics, plots=plots)
    if metrics["termination"] == Termination.INTERRUPTED.value:
        print(f"interrupted: kept {len(runs)} run(s) in {out} (termination: interrupted)",
              file=sys.stderr)
        return interrupt.exit_code()
    if progress is not None:
        progress.done()
    for r in metrics["runs"]:
        ttc = r["time_to_converge_s"]
        state = f"converged at {ttc:.2f} s" if r["converged"] else (
            f"NOT converged ({r['error'] or 'outside tolerance at the end'})")
        print(f"{r['name']:28s} {state}")
    print(f"wrote {out}/metrics.json, timeseries.csv" + (", convergence.png" if plots else ""))
    return 0
