"""The drift task (`drift-v1`): the driver asks for a drift with the wheel and the pedal;
did the car give it, the way a driver would want it?

Metrics (definitions with their reasons in docs/verdict.md):
- the driver's requests: where the wheel is held steady once the pedal is floored (or the
  scenario's `[driver] hold_windows_s`), each scored from 2 s after it starts; the
  request is beta_req = kappa_beta * delta_d (the by-wire mapping of Sec. III-A);
- hold: RMS of beta - beta_req over the scored windows;
- steadiness, per scored window: 5-95 % spreads of the applied throttle and wheel, and
  their dominant oscillation period where there is one;
- initiation, from activation (or the request, for a car nobody assists) to the first
  scored window: peak yaw rate over the drift's measured steady yaw rate;
- the response to each request (the first from activation, a changed request from its
  start, a road change inside it included): the sideslip overshoot past the request in
  the direction of the change, the settling time into a band about the request;
- recovery: from the driver's centred wheel to the hand-back (or, unassisted, to the car
  driving straight by the supervisor's own test);
- what the run was: plant, controller, termination, activation and hand-back times, spin,
  solver statistics, events.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controller.validation import check_fields, require_range
from drift_testbed.controllers.registry import get_controller_spec
from drift_testbed.tasks import metrics as m
from drift_testbed.tasks.api import SPIN_MIN_SPEED_MPS, SPIN_SIDESLIP_RAD, Criterion, Task

# terminations that are a result: the run's end, a spin, or a drive the driver ended
# (closed the window, the end key); the others cut the run short (Ctrl-C, a plant or
# controller failure)
_RAN_TO_END = ("completed", "spun_out", "ended_by_driver")


@dataclasses.dataclass(frozen=True)
class DriftThresholds:
    """The drift task's thresholds (drift-v1 defaults; reasons in docs/verdict.md).

    | field | unit | a run passes when |
    | --- | --- | --- |
    | activation_delay_max_s | s | the controller takes over within this of the full pedal |
    | hold_sideslip_rms_max_rad | rad | RMS of beta - beta_req over the scored windows <= |
    | throttle_spread_max_pct | % | every window's 5-95 % applied-throttle spread <= |
    | steer_spread_max_rad | rad | every window's 5-95 % applied-wheel spread <= |
    | sideslip_overshoot_max_rad | rad | beta swings past each new request by <= |
    | settling_time_max_s | s | beta stays within metrics.SETTLING_BAND_RAD of each request |
    |                     |   | from at most this after it (after activation, the first) |
    | yaw_rate_overshoot_max_ratio | - | initiation's peak |r| / the drift's steady |r| <= |
    | recovery_time_max_s | s | hand-back (or a straight car) within this of the centred wheel |
    """

    activation_delay_max_s: float = 0.3
    hold_sideslip_rms_max_rad: float = 0.05
    throttle_spread_max_pct: float = 25.0
    steer_spread_max_rad: float = 2.0
    sideslip_overshoot_max_rad: float = 0.1
    settling_time_max_s: float = 3.0
    yaw_rate_overshoot_max_ratio: float = 3.0
    recovery_time_max_s: float = 3.0

    def __post_init__(self) -> None:
        check_fields(self)
        require_range(self, "activation_delay_max_s", 0.0, 60.0, unit="s")
        require_range(self, "hold_sideslip_rms_max_rad", 0.0, math.pi / 2, low_open=True,
                      unit="rad")
        require_range(self, "throttle_spread_max_pct", 0.0, 100.0, unit="%")
        require_range(self, "steer_spread_max_rad", 0.0, 6 * math.pi, unit="rad",
                      why="the wheel turns 3 pi each way")
        require_range(self, "sideslip_overshoot_max_rad", 0.0, math.pi / 2, unit="rad")
        require_range(self, "settling_time_max_s", 0.0, 3600.0, unit="s")
        require_range(self, "yaw_rate_overshoot_max_ratio", 1.0, 100.0, unit="-")
        require_range(self, "recovery_time_max_s", 0.0, 3600.0, unit="s")


class DriftTask(Task):
    """Scores a drift run; see the module docstring and DriftThresholds."""

    def metrics(self, scenario, result) -> dict:
        rec = result.recorder
        sup = scenario.supervisor
        ts = scenario.nmpc.sample_time_s
        t = rec.column("time_s")
        end_s = float(t[-1]) if rec.rows else 0.0
        beta, v, r = (rec.column(c) for c in ("sideslip_rad", "speed_mps", "yaw_rate_radps"))
        delta_d = rec.column("driver_steer_rad")
        beta_req = sup.sideslip_gain * delta_d
        active, handing_back = m.authority(rec)
        authority = active | handing_back
        starts = np.flatnonzero(np.diff(np.concatenate([[0], authority.astype(int)])) == 1)
        activated = float(t[starts[0]]) if starts.size else None
        hb = np.flatnonzero(handing_back)
        deactivated = float(t[hb[0]]) if hb.size else None
        spans = m.request_spans(scenario.driver, sup.deactivation_steer_tol_rad,
                                sup.full_throttle_pct, scenario.duration_s)
        windows = m.scored_windows(spans, end_s)
        scored = m.in_windows(t, windows)
        e_beta = beta - beta_req
        true_v, true_beta = rec.column("true_speed_mps"), rec.column("true_sideslip_rad")
        moving = true_v > SPIN_MIN_SPEED_MPS
        max_beta = float(np.max(np.abs(true_beta[moving]))) if moving.any() else 0.0
        floored = m.full_throttle_time(scenario.driver, sup.full_throttle_pct)
        # the initiation starts when the controller takes over; with nobody assisting,
        # when the driver asks
        start = activated if activated is not None else (spans[0][0] if spans else None)
        init = m.initiation(t, r, start, windows)
        answers = m.responses(t, beta, beta_req, spans, windows, start, m.SETTLING_BAND_RAD)
        if answers:
            init["sideslip_overshoot_rad"] = answers[0]["sideslip_overshoot_rad"]
            init["settling_time_s"] = answers[0]["settling_time_s"]
        per_window = m.window_steadiness(t, rec.column("applied_throttle_pct"),
                                         rec.column("applied_steer_rad"), e_beta, windows)
        last_request_end = max((b for _a, b in spans), default=None)
        centred = (m.wheel_centred_at(t, delta_d, last_request_end, sup.deactivation_steer_tol_rad)
                   if last_request_end is not None else None)
        recovered = (m.recovered_at(t, beta, v, centred, sup, ts, SPIN_MIN_SPEED_MPS)
                     if centred is not None else None)
        back = deactivated if self._assists(scenario) else recovered
        on = active
        sim = float(t[-1] + ts) if rec.rows else 0.0
        tail = t >= (t[-1] - 1.0) if rec.rows else np.zeros(0, bool)
        wall = result.wall_time_s
        return {
            "scenario": scenario.name,
            "plant": result.plant_label,
            "controller": scenario.controller,
            "termination": result.termination.value,
            "sim_duration_s": sim,
            "wall_time_s": wall,
            "real_time_factor": sim / wall if wall > 0 else None,
            "full_throttle_at_s": floored,
            "activated_at_s": activated,
            "deactivated_at_s": deactivated,
            "activations": int(starts.size),
            "spun_out": bool(max_beta >= SPIN_SIDESLIP_RAD),
            "max_abs_sideslip_rad": max_beta,
            "sideslip_rms_error_rad": m.rms((beta - rec.column("sideslip_ref_rad"))[on]),
            "speed_rms_error_mps": m.rms((v - rec.column("speed_ref_mps"))[on]),
            "request_spans_s": [list(s) for s in spans],
            "hold_windows_s": windows,
            "hold_sideslip_rms_error_rad": m.rms(e_beta[scored]),
            "hold_speed_rms_error_mps": m.rms((v - rec.column("speed_ref_mps"))[scored & on]),
            "hold_yaw_rate_roughness_radps": m.yaw_rate_roughness(t, r, windows),
            "initiation": init,
            "responses": {
                "requests": answers,
                "sideslip_overshoot_max_rad": _max(a["sideslip_overshoot_rad"] for a in answers),
                "settling_time_max_s": _max_or_none(a["settling_time_s"] for a in answers),
            },
            "steadiness": {
                "windows": per_window,
                "throttle_spread_max_pct": _max(w["throttle_spread_pct"] for w in per_window),
                "steer_spread_max_rad": _max(w["steer_spread_rad"] for w in per_window),
            },
            "recovery": {"wheel_centred_at_s": centred, "recovered_at_s": recovered,
                         "handed_back_at_s": back,
                         "recovery_time_s": None if back is None or centred is None
                         else max(0.0, back - centred)},
            "final_speed_mps": float(v[-1]) if rec.rows else None,
            "final_abs_sideslip_rad": float(abs(beta[-1])) if rec.rows else None,
            "final_abs_yaw_rate_radps": float(np.max(np.abs(r[tail]))) if rec.rows else None,
            "nmpc": m.nmpc_summary(rec, ts),
            "assisted": self._assists(scenario),
            "events": [e.to_json() for e in result.events],
        }

    @staticmethod
    def _assists(scenario) -> bool:
        return get_controller_spec(scenario.controller).assists

    def criteria(self, metrics: dict) -> list[Criterion]:
        th = self.thresholds
        out = [_ran_to_end(metrics), _no_spin(metrics)]
        if metrics.get("assisted", True):
            act, floored = metrics.get("activated_at_s"), metrics.get("full_throttle_at_s")
            delay = None if act is None else (act - floored if floored is not None else 0.0)
            out.append(Criterion.check("activation_delay_s", delay, "<=",
                                       th.activation_delay_max_s, "s", "not activated"))
        out.append(Criterion.check("hold_sideslip_rms_error_rad",
                                   metrics.get("hold_sideslip_rms_error_rad"), "<=",
                                   th.hold_sideslip_rms_max_rad, "rad", "no hold scored"))
        st = metrics.get("steadiness") or {}
        out.append(Criterion.check("throttle_spread_pct", st.get("throttle_spread_max_pct"),
                                   "<=", th.throttle_spread_max_pct, "%", "no hold scored"))
        out.append(Criterion.check("steer_spread_rad", st.get("steer_spread_max_rad"), "<=",
                                   th.steer_spread_max_rad, "rad", "no hold scored"))
        init = metrics.get("initiation") or {}
        resp = metrics.get("responses") or {}
        out.append(Criterion.check("sideslip_overshoot_rad",
                                   resp.get("sideslip_overshoot_max_rad"), "<=",
                                   th.sideslip_overshoot_max_rad, "rad", "no request answered"))
        out.append(Criterion.check("settling_time_s", resp.get("settling_time_max_s"), "<=",
                                   th.settling_time_max_s, "s", "a request never settled"))
        out.append(Criterion.check("yaw_rate_overshoot_ratio",
                                   init.get("yaw_rate_overshoot_ratio"), "<=",
                                   th.yaw_rate_overshoot_max_ratio, "-", "no initiation"))
        rec = metrics.get("recovery") or {}
        missing = "not handed back" if metrics.get("assisted", True) else "not recovered"
        out.append(Criterion.check("recovery_time_s", rec.get("recovery_time_s"), "<=",
                                   th.recovery_time_max_s, "s", missing))
        return out


# a drift run's metrics.json as one flat row (a sweep's results.csv): column -> its path
ROW_FIELDS = {
    "spun_out": ("spun_out",),
    "sideslip_rms_error_rad": ("sideslip_rms_error_rad",),
    "speed_rms_error_mps": ("speed_rms_error_mps",),
    "hold_sideslip_rms_error_rad": ("hold_sideslip_rms_error_rad",),
    "hold_speed_rms_error_mps": ("hold_speed_rms_error_mps",),
    "throttle_spread_max_pct": ("steadiness", "throttle_spread_max_pct"),
    "steer_spread_max_rad": ("steadiness", "steer_spread_max_rad"),
    "sideslip_overshoot_rad": ("responses", "sideslip_overshoot_max_rad"),
    "settling_time_s": ("responses", "settling_time_max_s"),
    "yaw_rate_overshoot_ratio": ("initiation", "yaw_rate_overshoot_ratio"),
    "recovery_time_s": ("recovery", "recovery_time_s"),
    "activated_at_s": ("activated_at_s",),
    "deactivated_at_s": ("deactivated_at_s",),
    "qp_failures": ("nmpc", "qp_failures"),
    "activations": ("activations",),
    "max_abs_sideslip_rad": ("max_abs_sideslip_rad",),
    "final_abs_sideslip_rad": ("final_abs_sideslip_rad",),
    "real_time_factor": ("real_time_factor",),
    "wall_time_s": ("wall_time_s",),
}


def metrics_row(metrics: dict) -> dict:
    """ROW_FIELDS of a metrics.json (None where it has none)."""
    out = {}
    for column, path in ROW_FIELDS.items():
        node = metrics
        for key in path:
            node = node.get(key) if isinstance(node, dict) else None
        out[column] = node
    return out


def _no_spin(metrics: dict) -> Criterion:
    """The car did not spin: the true |beta| stayed below SPIN_SIDESLIP_RAD (the run ends
    there, sim.loop)."""
    c = Criterion.check("max_abs_sideslip_rad", metrics.get("max_abs_sideslip_rad"), "<",
                        SPIN_SIDESLIP_RAD, "rad", "no state")
    return c if c.passed or c.value is None else dataclasses.replace(c, text="spun out")


def _ran_to_end(metrics: dict) -> Criterion:
    """The run was not cut short (Ctrl-C, the driver, a plant or controller failure)."""
    term = metrics.get("termination")
    ok = term in _RAN_TO_END
    return Criterion("ran_to_end", float(ok), "==", 1.0, "-", ok, "" if ok else f"ended: {term}")


def _max(values) -> float | None:
    vals = [v for v in values if v is not None]
    return max(vals) if vals else None


def _max_or_none(values) -> float | None:
    """The largest value, None if any is None (a request that never settled) or none."""
    vals = list(values)
    return None if not vals or any(v is None for v in vals) else max(vals)
