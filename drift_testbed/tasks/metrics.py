"""Measures of a run's time history: the driver's requests, the scored windows, the hold
error, initiation, steadiness, recovery and solver statistics.

Pure functions of arrays and settings. The drift task (drift_testbed.tasks.drift) composes
them into metrics.json and judges them; their definitions are in docs/verdict.md.
"""

from __future__ import annotations

import numpy as np

from controller.supervisor import Mode
from drift_testbed.controllers.api import MODE_CODES
from drift_testbed.stats import timing_summary

# Each held request is scored from SETTLING_S after it starts: the car needs that long to
# settle into a new sideslip (the initiation measures score what happens before).
SETTLING_S = 2.0
# the band about the request within which a drift counts as settled (the hold threshold
# of drift-v1: a car inside it holds what was asked)
SETTLING_BAND_RAD = 0.05
# percentiles of a steadiness spread: the band the signal spends 90 % of the window in,
# so one spike (a QP hiccup, a kerb) does not count as unsteady driving
SPREAD_PERCENTILES = (5.0, 95.0)
# an oscillation is "dominant" where the detrended signal's autocorrelation has a peak
# of at least this at some lag (a sinusoid: 1; white noise: about 0)
PERIOD_MIN_CORRELATION = 0.3


def steady_steering_spans(driver, steer_tol_rad: float, end_s: float) -> list[tuple]:
    """Stretches of constant steering beyond steer_tol_rad: between two equal points of a
    "linear" table; from a point to the next, and the last to end_s, of a "hold" one."""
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


def full_throttle_time(driver, full_throttle_pct: float) -> float | None:
    """The first time the driver's pedal table reaches full throttle (None if never)."""
    for t, p in zip(driver.throttle_time_s, driver.throttle_pct, strict=True):
        if p >= full_throttle_pct:
            return float(t)
    return None


def request_spans(driver, steer_tol_rad: float, full_throttle_pct: float,
                  end_s: float) -> list[tuple[float, float]]:
    """Where the driver asks for a steady drift: the table's hold_windows_s if given, else
    the steady-steering stretches that start once the driver has floored the pedal (a
    steady wheel before that is cornering, not a drift request)."""
    if driver.hold_windows_s is not None:
        return [(float(a), float(b)) for a, b in driver.hold_windows_s]
    floored = full_throttle_time(driver, full_throttle_pct)
    if floored is None:
        return []
    return [(float(a), float(b)) for a, b in steady_steering_spans(driver, steer_tol_rad, end_s)
            if a >= floored - 1e-9]


def scored_windows(spans, end_s: float, settling_s: float = SETTLING_S) -> list[list[float]]:
    """Each span without its first settling_s, cut at end_s (a run that ended early is
    scored on what it ran); empty windows dropped."""
    out = []
    for a, b in spans:
        lo, hi = a + settling_s, min(b, end_s)
        if hi > lo:
            out.append([float(lo), float(hi)])
    return out


def in_windows(t, windows) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    mask = np.zeros(t.size, dtype=bool)
    for lo, hi in windows:
        mask |= (t >= lo) & (t <= hi)
    return mask


def rms(x) -> float | None:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def spread(x) -> float | None:
    """The 5-95 % percentile spread of x (NaN ignored; None if empty)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    lo, hi = np.percentile(x, SPREAD_PERCENTILES)
    return float(hi - lo)


def dominant_period(t, x, min_correlation: float = PERIOD_MIN_CORRELATION) -> float | None:
    """The period of x's dominant oscillation (s), or None if it has none.

    The linear trend is removed (a slow drift of the trim is not an oscillation); the
    period is the lag of the autocorrelation's highest peak after its first zero crossing,
    if that peak reaches min_correlation and the window holds at least two periods."""
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    ok = np.isfinite(x)
    t, x = t[ok], x[ok]
    if x.size < 8:
        return None
    x = x - np.polyval(np.polyfit(t - t[0], x, 1), t - t[0])
    energy = float(np.dot(x, x))
    if energy <= 1e-12 * x.size:
        return None
    n = x.size
    spectrum = np.fft.rfft(x, 2 * n)
    # the biased estimate (divided by n at every lag): a sinusoid of k periods in the
    # window peaks at 1 - 1/k, so two periods reach 0.5 and noise stays near 0
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[: n // 2 + 1] / energy
    below = np.flatnonzero(acf < 0)
    if not below.size:
        return None
    lags = np.arange(below[0], acf.size)
    k = int(np.argmax(acf[lags]))
    if acf[lags[k]] < min_correlation:
        return None
    return float(lags[k] * np.median(np.diff(t)))


def window_steadiness(t, throttle_pct, steer_rad, sideslip_err_rad, windows) -> list[dict]:
    """Per scored window: the 5-95 % spreads of the applied throttle (%) and wheel (rad),
    the dominant period of each where there is one, and the hold error."""
    out = []
    for lo, hi in windows:
        sel = (t >= lo) & (t <= hi)
        out.append({
            "start_s": float(lo), "end_s": float(hi),
            "throttle_spread_pct": spread(throttle_pct[sel]),
            "steer_spread_rad": spread(steer_rad[sel]),
            "throttle_period_s": dominant_period(t[sel], throttle_pct[sel]),
            "steer_period_s": dominant_period(t[sel], steer_rad[sel]),
            "sideslip_rms_error_rad": rms(sideslip_err_rad[sel]),
        })
    return out


def response(t, beta, beta_req, start_s: float, window, previous_rad: float,
             band_rad: float) -> dict:
    """How the car answers one request: from start_s (the request, or the activation for
    the first) to the end of its scored window (settling included).

    - sideslip_overshoot_rad: how far beta swings past the new request in the direction
      of the change from previous_rad (the request before; 0 before the first), >= 0;
    - settling_time_s: from start_s until |beta - request| stays within band_rad to the
      window's end (None if it is outside then)."""
    lo, hi = window
    upto = (t >= start_s) & (t <= hi)
    out = {"start_s": float(start_s), "request_rad": None, "sideslip_overshoot_rad": None,
           "settling_time_s": None}
    held = (t >= lo) & (t <= hi)
    if not upto.any() or not held.any():
        return out
    request = float(np.nanmedian(beta_req[held]))
    out["request_rad"] = request
    direction = float(np.sign(request - previous_rad))
    if direction:
        past = direction * (beta[upto] - beta_req[upto])
        out["sideslip_overshoot_rad"] = float(max(0.0, np.nanmax(past)))
    err = np.abs(beta[upto] - beta_req[upto])
    ts = t[upto]
    if err[-1] <= band_rad:
        outside = np.flatnonzero(~(err <= band_rad))
        settled_at = ts[outside[-1] + 1] if outside.size else ts[0]
        out["settling_time_s"] = float(settled_at - start_s)
    return out


def responses(t, beta, beta_req, spans, windows, first_start_s: float | None,
              band_rad: float) -> list[dict]:
    """response() of every request span that has a scored window, in order; the first
    starts at first_start_s (the activation) if given, each later one at its span's
    start, its previous request the one before."""
    out = []
    previous = 0.0
    for i, (a, _b) in enumerate(spans):
        window = next((w for w in windows if a <= w[0] <= _b), None)
        if window is None:
            continue
        start = first_start_s if (i == 0 and first_start_s is not None) else a
        r = response(t, beta, beta_req, start, window, previous, band_rad)
        out.append(r)
        if r["request_rad"] is not None:
            previous = r["request_rad"]
    return out


def initiation(t, r, start_s: float | None, windows) -> dict:
    """How hard the car rotates to build the drift, from start_s (activation, or the
    request when nothing assists) to the first scored window's start:

    - yaw_rate_peak_radps: the largest |r| in that stretch;
    - yaw_rate_steady_radps: the median |r| in the first scored window (the drift's own
      yaw rate, measured, not a model's);
    - yaw_rate_overshoot_ratio: peak / steady."""
    out = {"start_s": start_s, "yaw_rate_peak_radps": None, "yaw_rate_steady_radps": None,
           "yaw_rate_overshoot_ratio": None}
    if start_s is None or not windows:
        return out
    lo, hi = windows[0]
    build = (t >= start_s) & (t <= max(lo, start_s))
    first = (t >= lo) & (t <= hi)
    if not build.any() or not first.any():
        return out
    peak = float(np.nanmax(np.abs(r[build])))
    steady = float(np.nanmedian(np.abs(r[first])))
    out["yaw_rate_peak_radps"] = peak
    out["yaw_rate_steady_radps"] = steady
    out["yaw_rate_overshoot_ratio"] = peak / steady if steady > 1e-6 else None
    return out


def recovered_at(t, beta, v, after_s: float, sup, sample_time_s: float,
                 min_speed_mps: float) -> float | None:
    """First time after after_s at which |beta|, low-passed as the supervisor does
    (deactivation_filter_time_s), has stayed within deactivation_sideslip_tol_rad for
    deactivation_dwell_s while the car moved faster than min_speed_mps; None if never."""
    tf = sup.deactivation_filter_time_s
    alpha = 1.0 if tf == 0 else min(1.0, sample_time_s / tf)
    filtered = 0.0
    since = None
    for k in range(t.size):
        filtered = beta[k] if k == 0 else filtered + alpha * (beta[k] - filtered)
        calm = (t[k] >= after_s and abs(filtered) <= sup.deactivation_sideslip_tol_rad
                and v[k] > min_speed_mps)
        if not calm:
            since = None
            continue
        since = t[k] if since is None else since
        if t[k] - since >= sup.deactivation_dwell_s - 1e-9:
            return float(t[k])
    return None


def wheel_centred_at(t, driver_steer_rad, after_s: float, steer_tol_rad: float) -> float | None:
    """First sample at or after after_s with the driver's wheel within steer_tol_rad."""
    sel = np.flatnonzero((t >= after_s) & (np.abs(driver_steer_rad) <= steer_tol_rad))
    return float(t[sel[0]]) if sel.size else None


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


def authority(rec) -> tuple[np.ndarray, np.ndarray]:
    """(active, handing_back) per sample: the controller has authority / is handing it
    back. From the assisted controller's mode codes (0 driver, 1 active, 2 handover) where
    it logs them; a controller without modes is active whenever it says so, and hands
    back where its authority ends."""
    if "mode" in rec.columns:
        mode = rec.column("mode")
        return mode == MODE_CODES[Mode.ACTIVE], mode == MODE_CODES[Mode.HANDOVER]
    on = rec.column("active") > 0
    ends = np.zeros_like(on)
    ends[1:] = on[:-1] & ~on[1:]
    return on, ends
