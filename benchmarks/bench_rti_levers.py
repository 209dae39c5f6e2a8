"""RTI levers, measured in one process: grid, HPIPM mode, tolerance, warm start.

    python benchmarks/bench_rti_levers.py [--quality] [VARIANT ...]

A variant is a comma-separated list of NMPC overrides, e.g.
"shooting_intervals=20,qp_mode=speed,qp_tolerance=1e-4" ("" = the shipped settings).
For each: the RTI step time over the `drift-testbed bench` closed loop (single-track
plant, straight start at 15 m/s towards V = 20 m/s, beta = -0.43 rad), the QP
iterations and failures; with --quality also nominal-convergence (all six starts,
slowest convergence time) and paper-drift (activation, hand-back, hold RMS).
One JSON line per variant. Timings on a shared machine: compare ratios within a run.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

from controller.model import disturbed_step_function
from controller.nmpc import NmpcSettings, RtiNmpc
from controller.ocp import nominal_parameters
from controller.rti_timing import SampleBreakdown
from controller.validation import replace_checked
from controller.vehicle import VehicleParams
from drift_testbed.controllers.integrator import CommandIntegrator
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.single_track import SingleTrackPlant

DEFAULT_VARIANTS = [
    "shooting_intervals=80,qp_mode=robust,qp_tolerance=1e-6",
    "shooting_intervals=80,qp_mode=speed,qp_tolerance=1e-6",
    "shooting_intervals=80,qp_mode=speed,qp_tolerance=1e-4",
    "shooting_intervals=40,qp_mode=speed,qp_tolerance=1e-4",
    "shooting_intervals=24,qp_mode=speed,qp_tolerance=1e-4",
    "shooting_intervals=20,qp_mode=speed,qp_tolerance=1e-4",
    "shooting_intervals=16,qp_mode=speed,qp_tolerance=1e-4",
]


def parse(variant: str) -> dict:
    out = {}
    for item in filter(None, (v.strip() for v in variant.split(","))):
        key, value = item.split("=")
        default = getattr(NmpcSettings(), key)
        out[key] = (value.lower() == "true" if isinstance(default, bool)
                    else type(default)(float(value)) if isinstance(default, int | float)
                    else value)
    return out


def interval_error(nmpc: RtiNmpc, fine) -> float:
    """Largest |beta| error of one shooting interval of the plan against 1 ms RK4 steps."""
    X, U, t = nmpc.plan_states, nmpc.plan_inputs, nmpc.plan_times_s
    worst = 0.0
    for j in range(nmpc.n):
        xf = X[j]
        for _ in range(int(round((t[j + 1] - t[j]) / 1e-3))):
            xf = np.asarray(fine(xf, U[j], np.zeros(3))).ravel()
        p = nominal_parameters(nmpc.vehicle)
        xg = np.asarray(nmpc.ocp.step(X[j], U[j], p, t[j + 1] - t[j])).ravel()
        worst = max(worst, abs(xf[1] - xg[1]))
    return worst


def timing(settings: NmpcSettings, duration_s: float = 6.0) -> dict:
    vp = VehicleParams()
    nmpc = RtiNmpc(settings, vp)
    plant = SingleTrackPlant(vehicle=vp)
    plant.reset(PlanarState(speed_mps=15.0))
    cmds = CommandIntegrator(settings, 0.0, 0.0)
    nmpc.reset(np.concatenate([plant.measure(), cmds.value]), (20.0, -0.43))
    total, call, iters, fails = [], [], [], 0
    parts = SampleBreakdown(nmpc) if nmpc.library else None
    fine, errors = disturbed_step_function(vp, 1e-3), []
    for k in range(int(round(duration_s / settings.sample_time_s))):
        x = np.concatenate([plant.measure(), cmds.value])
        if parts:
            parts.before(x)
        u, info = nmpc.step(x)
        if parts:
            parts.after()
        total.append(info.total_ms)
        call.append(info.compiled_ms)
        iters.append(info.qp_iterations)
        fails += not info.success
        if k % 25 == 0 and k < 300:  # the transient of the first 3 s, outside the timing
            errors.append(interval_error(nmpc, fine))
        for _ in range(10):
            cmds.integrate(u, plant.timestep_s)
            plant.apply(vp.steering_ratio * cmds.steer_wheel_rad, cmds.throttle_pct)
            plant.step()
    final = plant.measure()
    med = {} if parts is None else {
        "linearisation_median_ms": float(np.median(parts.linearisation_ms)),
        "qp_median_ms": float(np.median(parts.qp_ms))}
    return {"rti_median_ms": float(np.median(total)), "rti_p99_ms": float(np.percentile(total, 99)),
            "compiled_median_ms": float(np.median(call)), **med,
            "qp_iterations_mean": float(np.mean(iters)),
            "qp_iterations_max": int(np.max(iters)), "qp_failures": fails,
            "beta_interval_error_rad": max(errors),
            "final_error": [round(float(final[0] - 20.0), 4), round(float(final[1] + 0.43), 5)]}


def quality(overrides: dict) -> dict:
    from drift_testbed.runs.convergence import run_convergence
    from drift_testbed.runs.drift import run_drift
    from drift_testbed.scenario import load

    sets = [f"nmpc.{k}={v}" for k, v in overrides.items()]
    runs: list = []
    nc = run_convergence(load("nominal-convergence", sets), runs)
    ttc = [r["time_to_converge_s"] for r in nc["runs"]]
    pd = run_drift(load("paper-drift", sets)).metrics
    return {"nc_all_converged": nc["all_converged"],
            "nc_slowest_s": max((t for t in ttc if t is not None), default=None),
            "nc_qp_failures": nc["nmpc"]["qp_failures"],
            "pd_activated_at_s": pd.get("activated_at_s"),
            "pd_deactivated_at_s": pd.get("deactivated_at_s"),
            "pd_hold_rms_rad": pd.get("hold_sideslip_rms_error_rad"),
            "pd_qp_failures": pd["nmpc"]["qp_failures"],
            "pd_real_time_factor": pd.get("real_time_factor")}


if __name__ == "__main__":
    args = sys.argv[1:]
    with_quality = "--quality" in args
    variants = [a for a in args if a != "--quality"] or DEFAULT_VARIANTS
    print(json.dumps({"load_average": os.getloadavg(), "time": time.strftime("%H:%M:%S")}))
    for v in variants:
        overrides = parse(v)
        row = {"variant": v, **timing(replace_checked(NmpcSettings(), **overrides))}
        if with_quality:
            row.update(quality(overrides))
        print(json.dumps(row), flush=True)
