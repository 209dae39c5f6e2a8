"""What a drift run's metrics.json says (definitions in the README, "Outputs of a drift run")."""

from __future__ import annotations

import numpy as np

from drift_testbed.sim.loop import SPIN_MIN_SPEED_MPS, SPIN_SIDESLIP_RAD
from drift_testbed.stats import timing_summary

SETTLING_S = 2.0
# codes of the "mode" column the assisted controller logs
ACTIVE_CODE, HANDOVER_CODE = 1.0, 2.0


def steady_steering_spans(driver, steer_tol_rad: float, end_s: float) -> list[tuple]:
    """Where the driver asks for a steady drift: the table's hold_windows_s if given, else
    the stretches of constant steering beyond steer_tol_rad (between two equal points of
    a "linear" table; from a point to the next, and the last to end_s, of a "hold" one)."""
    if driver.hold_windows_s is not None:
        return [(float(a), float(b)) for a, b in driver.hold_windows_s]
    times, vals = driver.steer_time_s, driver.steer_wheel_rad
    out = []
    if driver.interpolation == "hold":
        ends = [*times[1:], max(end_s, times[-1])]
        for i, (a, b, v) in enumerate(zip(times, ends, vals, strict=True)):
            if abs(v) <= steer_tol_rad or b <= a:
                continue
            if out and i > 0 and vals[i - 1] == v and out[-1][1] == a:
                out[-1] = (out[-1][0], b)  # a repeated value continues the same stretch
            else:
                out.append((a, b))
        return out
    for a, b, va, vb in zip(times, times[1:], vals, vals[1:], strict=False):
        if va == vb and abs(va) > steer_tol_rad:
            out.append((a, b))
    return out


def hold_windows(scenario, active_span) -> list[list[float]]:
    """The steady-steering spans (steady_steering_spans) inside the active span, each
    trimmed by SETTLING_S at its start (where tracking errors are scored)."""
    if active_span is None:
        return []
    t0, t1 = active_span
    out = []
    for a, b in steady_steering_spans(scenario.driver,
                                      scenario.supervisor.deactivation_steer_tol_rad, t1):
        lo, hi = max(a, t0) + SETTLING_S, min(b, t1)
        if hi > lo:
            out.append([float(lo), float(hi)])
    return out


ROUGHNESS_WINDOW_S = 0.05


def yaw_rate_roughness(t, r, windows, window_s: float = ROUGHNESS_WINDOW_S) -> float | None:
    """RMS of r minus its centred moving average over window_s, pooled over the windows
    [[t0, t1], ...]: the step-to-step fuzz of the yaw rate (a chattering tyre contact),
    not its slow motion. Only samples whose whole averaging window lies inside a window
    count; None if there are none."""
    t, r = np.asarray(t, dtype=float), np.asarray(r, dtype=float)
    if t.size < 2:
        return None
    n = max(1, int(round(window_s / float(np.median(np.diff(t))))))
    n += 1 - n % 2  # odd, so the average is centred on its sample
    half = n // 2
    residuals = []
    for lo, hi in windows:
        x = r[(t >= lo) & (t <= hi)]
        if x.size < n:
            continue
        ma = np.convolve(x, np.ones(n) / n, mode="valid")
        residuals.append(x[half:x.size - half] - ma)
    return rms(np.concatenate(residuals)) if residuals else None


def rms(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def nmpc_summary(rec, sample_time_s: float) -> dict | None:
    """Solver statistics of the samples where an NMPC ran (None if the controller has none).
    `successful_solves_while_active` tells a controller that never solved a QP apart."""
    if "qp_failed" not in rec.columns:
        return None
    solve_ms = rec.column("solve_time_ms")
    solved = np.isfinite(solve_ms)
    failed = rec.column("qp_failed")
    return {
        "solves": int(solved.sum()),
        "qp_failures": int(np.nansum(failed)),
        "successful_solves": int(np.sum(solved & (failed == 0))),
        "solve_time_ms": timing_summary(solve_ms),
        "deadline_misses": int(np.sum(solve_ms[solved] > 1e3 * sample_time_s)),
    }


def _mode_column(rec) -> np.ndarray:
    """Mode codes (0 driver, 1 active, 2 handover); a controller without modes is active
    whenever it says so."""
    if "mode" in rec.columns:
        return rec.column("mode")
    return rec.column("active") * ACTIVE_CODE


def drift_metrics(scenario, result, plant_label: str) -> dict:
    """metrics.json of a drift run (a sim.loop.LoopResult on the scenario's plant)."""
    rec = result.recorder
    t = rec.column("time_s")
    mode = _mode_column(rec)
    v, beta = rec.column("speed_mps"), rec.column("sideslip_rad")
    on = mode == ACTIVE_CODE
    starts = np.flatnonzero(np.diff(np.concatenate([[0], (mode > 0).astype(int)])) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate([(mode == ACTIVE_CODE).astype(int), [0]]))
                          == -1)
    activated = float(t[starts[0]]) if starts.size else None
    deactivated = None
    handover = np.flatnonzero(mode == HANDOVER_CODE)
    if handover.size:
        deactivated = float(t[handover[0]])
    span = None
    if activated is not None:
        span = (activated, float(t[ends[0]]) if ends.size else float(t[-1]))
    # the spin-out is judged on the plant's true state, as sim.loop does
    true_v, true_beta = rec.column("true_speed_mps"), rec.column("true_sideslip_rad")
    moving = true_v > SPIN_MIN_SPEED_MPS
    max_beta = float(np.max(np.abs(true_beta[moving]))) if moving.any() else 0.0
    windows = hold_windows(scenario, span)
    in_hold = np.zeros_like(on)
    for lo, hi in windows:
        in_hold |= (t >= lo) & (t <= hi) & on
    e_beta = beta - rec.column("sideslip_ref_rad")
    e_v = v - rec.column("speed_ref_mps")
    ts = scenario.nmpc.sample_time_s
    sim = float(t[-1] + ts) if rec.rows else 0.0
    tail = t >= (t[-1] - 1.0) if rec.rows else np.zeros(0, bool)
    wall = result.wall_time_s
    return {
        "scenario": scenario.name,
        "plant": plant_label,
        "controller": scenario.controller,
        "termination": result.termination.value,
        "sim_duration_s": sim,
        "wall_time_s": wall,
        "real_time_factor": sim / wall if wall > 0 else None,
        "activated_at_s": activated,
        "deactivated_at_s": deactivated,
        "activations": int(starts.size),
        "spun_out": bool(max_beta >= SPIN_SIDESLIP_RAD),
        "max_abs_sideslip_rad": max_beta,
        "sideslip_rms_error_rad": rms(e_beta[on]),
        "speed_rms_error_mps": rms(e_v[on]),
        "hold_windows_s": windows,
        "hold_sideslip_rms_error_rad": rms(e_beta[in_hold]),
        "hold_speed_rms_error_mps": rms(e_v[in_hold]),
        "hold_yaw_rate_roughness_radps": yaw_rate_roughness(t, rec.column("yaw_rate_radps"),
                                                            windows),
        "final_speed_mps": float(v[-1]) if rec.rows else None,
        "final_abs_sideslip_rad": float(abs(beta[-1])) if rec.rows else None,
        "final_abs_yaw_rate_radps": float(np.max(np.abs(rec.column("yaw_rate_radps")[tail])))
        if rec.rows else None,
        "nmpc": nmpc_summary(rec, ts),
        "events": [e.to_json() for e in result.events],
    }
