"""Velocity-form NMPC solved by the Real-Time Iteration (paper Sec. III-B).

The OCP (multiple shooting, ERK4, cost, bounds, grid) is declared once in
controller.ocp; controller.rti_sample builds the Functions of one sample from it.

RTI: one Gauss-Newton SQP iteration per sample:
- preparation: linearise Phi along the current guess (the previous solution
  shifted by one sample Ts) and build the QP in the step variables;
- feedback: fix d xi_0 = measured - guess_0 through equal bounds, solve the QP
  with HPIPM (stage-wise OCP structure), add the step, shift the plan by Ts.

Two paths compute the same sample (a test checks that they agree step by step):
- compiled (default, `jit = true`): the whole sample (observer update,
  linearisation, QP, expansion, shift) is one generated C function, compiled
  once and cached (controller.compiled), called once per sample on the
  preallocated buffers that hold the controller's state;
- interpreted (`jit = false`, or no C compiler: one warning): the same CasADi
  Functions called one by one. prepare() / feedback() / shift() / observe()
  always take this path.

A failed QP (solver status, or non-finite plan) is never hidden: it is counted,
reported in the step's SolveInfo, and the controller falls back to the previous
plan shifted by one sample, re-simulated from the measured state so that the
next linearisation starts gap-free.
"""

from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import numpy as np

from controller.compiled import (
    CompiledLibrary,
    CompilerUnavailable,
    buffered_call,
    warn_interpreted,
)
from controller.errors import StateError
from controller.model import MIN_SPEED_MPS, NU, NX, ode_function_with_friction
from controller.ocp import ND, NP, THROTTLE_ANCHOR, build_ocp, nominal_parameters
from controller.rti_sample import STATE_SCALE, RtiFunctions, interpolation_matrices
from controller.validation import check_fields, require, require_range, short_repr
from controller.vehicle import VehicleParams

WEIGHT_NORMALISATIONS = ("squared", "literal")
DISTURBANCE_CHANNELS = ("speed", "sideslip", "yaw_rate")  # order of d: [dV/dt, dbeta/dt, dr/dt]
QP_MODES = ("robust", "balance", "speed", "speed_abs")  # HPIPM's solver modes


@dataclasses.dataclass(frozen=True)
class NmpcSettings:
    """NMPC settings; defaults from paper Sec. IV except where noted below (each
    deviation and its evidence: docs/design-choices.md).

    | field | unit | meaning |
    | --- | --- | --- |
    | sample_time_s | s | Ts (paper: 10 ms) |
    | horizon_steps | - | T / Ts: the horizon T in samples (paper: not given) |
    | shooting_intervals | - | N, intervals of the shooting grid over T (N = T / Ts: uniform) |
    | max_speed_mps | m/s | V_max, scales the speed weight |
    | max_sideslip_rad | rad | beta_max, scales the sideslip weight |
    | max_steer_wheel_rad | rad | delta_c bound (steering-wheel angle) |
    | max_throttle_pct / min_stage_throttle_pct / min_terminal_throttle_pct | % | tau_c bounds |
    | max_steer_rate_radps | rad/s | u_delta bound (steering-wheel rate) |
    | max_throttle_rate_pctps | %/s | u_tau bound |
    | weight_speed, weight_sideslip, weight_steer_rate, weight_throttle_rate | - | numerators of W |
    | weight_normalisation | - | "literal": w = num / max; "squared": w = num / max^2 |
    | weight_front_slip, front_slip_scale_rad | -, rad | weight of the front-slip soft limit |
    | front_slip_limit_fraction | - | front slip free up to this share of Fiala's saturation |
    | weight_sideslip_rate, max_sideslip_rate_radps | -, rad/s | soft limit on abs(d beta/dt) |
    | weight_throttle_variation | - | numerator of the cost on tau_c - filtered applied throttle |
    | throttle_variation_filter_time_s | s | time constant of that filtered throttle (the anchor) |
    | weight_yaw_rate, yaw_rate_scale_radps | -, rad/s | weight of the yaw-rate soft limit |
    | max_yaw_rate_ratio | - | abs(r) free up to this x mu g / V |
    | yaw_rate_horizon_s | s | the limit applies over this first part of the plan |
    | integrator_substeps | - | ERK4 steps per shooting interval |
    | qp_max_iterations | - | HPIPM iteration cap (cap reached = failed solve) |
    | qp_tolerance | - | HPIPM stationarity/equality/inequality/complementarity tolerance |
    | qp_mode | - | HPIPM mode: robust, balance, speed, speed_abs |
    | qp_warm_start | - | HPIPM primal warm start (from the shifted plan: a zero step) |
    | jit | - | the whole RTI sample as C, compiled once and cached (false: interpreted) |
    | disturbance_observer | - | offset-free extension (not in the paper) |
    | disturbance_filter_time_s | s | time constant of the disturbance estimate |
    | disturbance_channels | - | observer channels: subset of "speed,sideslip,yaw_rate" (others 0) |
    | initiation_disturbance_filter_time_s | s | the observer's time constant there (<= hold's) |
    | initiation_time_s | s | the initiation: this long after reset() (the activation) ... |
    | initiation_min_sideslip_rad | rad | ... while abs(beta) >= this (a slide) and d_r r >= 0 |
    | max_disturbance_speed_mps2 | m/s^2 | bound of the estimate on dV/dt |
    | max_disturbance_sideslip_radps | rad/s | bound of the estimate on dbeta/dt |
    | max_disturbance_yaw_rate_radps2 | rad/s^2 | bound of the estimate on dr/dt |
    """

    sample_time_s: float = 0.01
    # Each default that is not the paper's has one line here saying what and why; the
    # measurements behind it, per plant and with their commits, are in
    # docs/design-choices.md (one home for those numbers).
    # T = 0.8 s: the shortest horizon that converges from all six nominal starts.
    horizon_steps: int = 80
    # 20 intervals, 10 ms growing to 70 ms: the closed loop of 80 uniform intervals for a
    # quarter of the RTI time (benchmarks/bench_rti_levers.py --quality).
    shooting_intervals: int = 20
    max_speed_mps: float = 50.0
    max_sideslip_rad: float = math.pi / 3
    max_steer_wheel_rad: float = 3 * math.pi
    max_throttle_pct: float = 100.0
    min_stage_throttle_pct: float = 0.0
    min_terminal_throttle_pct: float = -100.0
    # The steering actuator's own rate, 2 rad/s at the road wheel (an electric rack) over
    # the steering ratio 0.048: with the paper's pi rad/s the counter-steer comes too late.
    max_steer_rate_radps: float = 2.0 / 0.048
    max_throttle_rate_pctps: float = 1500.0
    # Numerators of W; with the paper's 1e3 for speed the car settles in a slow donut.
    weight_speed: float = 1e4
    weight_sideslip: float = 1e3
    # 50 (paper 1.5e3): a quick catch with the actuator's rate bound on wheel-spin plants.
    weight_steer_rate: float = 50.0
    # 300 (paper 1e3): a quicker lift when the rear lets go.
    weight_throttle_rate: float = 300.0
    # w = num / max^2 (Bryson); the paper's literal num / max diverges.
    weight_normalisation: str = "squared"
    # Not in the paper: a soft limit on the front slip past front_slip_limit_fraction of
    # Fiala's saturation slip (controller.ocp.front_slip_excess): past saturation the
    # linearised model sees no steering authority. 0 = the paper's cost.
    weight_front_slip: float = 1000.0
    front_slip_scale_rad: float = 0.05
    front_slip_limit_fraction: float = 0.8
    # Not in the paper, off: a soft limit on abs(d beta / dt) (Sun et al.'s sideslip-rate
    # restriction, which the paper cites). 0 = the paper's cost.
    weight_sideslip_rate: float = 0.0
    max_sideslip_rate_radps: float = 1.0
    # Not in the paper, off: a cost on the plan's throttle away from the applied throttle
    # low-pass filtered (the anchor, set every sample), so that plans pay for a throttle
    # cycle; it ends CommonRoad's cycle but settles that car off the request. 0 = the
    # paper's cost.
    weight_throttle_variation: float = 0.0
    throttle_variation_filter_time_s: float = 1.0
    # Not in the paper: a soft limit on abs(r) beyond 1.3 x mu g / V, the yaw rate the
    # road's grip can hold (controller.ocp.yaw_rate_excess), so that the plan
    # counter-steers as an over-rotation builds. 0 = the paper's cost.
    weight_yaw_rate: float = 100.0
    max_yaw_rate_ratio: float = 1.3
    yaw_rate_horizon_s: float = 0.4
    yaw_rate_scale_radps: float = 0.1
    integrator_substeps: int = 1
    qp_max_iterations: int = 50
    # 1e-6: in speed_abs it bounds only the duality measure; 1e-4 saves ~0.01 ms per QP
    # but doubles the first move's error against a converged QP.
    qp_tolerance: float = 1e-6
    # the fastest HPIPM mode whose first move stays within 0.015 rad/s of a converged QP
    # (benchmarks/bench_rti_qp_solvers.py --modes).
    qp_mode: str = "speed_abs"
    qp_warm_start: bool = False
    jit: bool = True
    # Not in the paper: offset-free NMPC. A constant disturbance on [dV/dt, dbeta/dt,
    # dr/dt], estimated from the one-step prediction error and added to the model, so that
    # model mismatch leaves no steady offset. Off: the paper's controller. 2 s: removes the
    # offset within the first hold, slow enough not to learn the wheel spin-up transient.
    disturbance_observer: bool = True
    disturbance_filter_time_s: float = 2.0
    disturbance_channels: str = "speed,sideslip,yaw_rate"
    # Not in the paper, available and off (2.0 = the hold's rate): the observer learning
    # faster in the initiation, the initiation_time_s after activation, while the car
    # slides (abs(beta) >= initiation_min_sideslip_rad) and its yaw estimate is not against
    # the rotation (d_r r >= 0). At 1 s it catches the over-rotation on a road slipperier
    # than the model before the friction estimate can know the road (first 30 Monte-Carlo
    # draws: double-track 15 -> 19), but the drift-v1 matrix loses MuJoCo wet (settling
    # 3.39 s); without the yaw estimate's sign gate CommonRoad paper-drift-deep spins (the
    # rear's lag learnt at 1 s).
    # docs/results/road-changes.md
    initiation_disturbance_filter_time_s: float = 2.0
    initiation_time_s: float = 2.0
    initiation_min_sideslip_rad: float = 0.1
    # About 0.5 g, 2 rad/s and 2 rad/s^2: above what a steady drift's mismatch needs, so
    # that one bad measurement or the throttle step's transient does not throw the
    # prediction off.
    max_disturbance_speed_mps2: float = 5.0
    max_disturbance_sideslip_radps: float = 2.0
    max_disturbance_yaw_rate_radps2: float = 2.0

    def __post_init__(self) -> None:
        check_fields(self)
        _check_bounds(self)  # each field alone first, so an error names the field at fault
        require(self.sample_time_s > 0, self, "sample_time_s", "must be > 0")
        require(2 <= self.horizon_steps <= 1000, self, "horizon_steps", "must be in [2, 1000]")
        require(self.integrator_substeps >= 1, self, "integrator_substeps", "must be >= 1")
        # >= 2: the first interval is one sample (u_0 is applied for Ts), another one covers T
        require(2 <= self.shooting_intervals <= self.horizon_steps, self, "shooting_intervals",
                f"must be in [2, horizon_steps = {self.horizon_steps}]")
        require(self.qp_max_iterations >= 1, self, "qp_max_iterations", "must be >= 1")
        require(self.disturbance_filter_time_s >= self.sample_time_s, self,
                "disturbance_filter_time_s", "must be >= sample_time_s")
        require(self.initiation_disturbance_filter_time_s >= self.sample_time_s, self,
                "initiation_disturbance_filter_time_s", "must be >= sample_time_s")
        for name in ("max_speed_mps", "max_sideslip_rad", "max_steer_wheel_rad",
                     "max_steer_rate_radps", "max_throttle_rate_pctps", "weight_speed",
                     "weight_sideslip", "weight_steer_rate", "weight_throttle_rate"):
            require(getattr(self, name) > 0, self, name, "must be > 0")
        require(self.min_stage_throttle_pct < self.max_throttle_pct, self,
                "min_stage_throttle_pct", "must be < max_throttle_pct")
        require(self.min_terminal_throttle_pct < self.max_throttle_pct, self,
                "min_terminal_throttle_pct", "must be < max_throttle_pct")
        require(self.qp_mode in QP_MODES, self, "qp_mode",
                f"must be one of {QP_MODES}, got {short_repr(self.qp_mode)}")
        channels = self.disturbance_channel_names
        require(bool(channels) and set(channels) <= set(DISTURBANCE_CHANNELS)
                and len(set(channels)) == len(channels), self, "disturbance_channels",
                f"must be a comma-separated subset of {DISTURBANCE_CHANNELS}, "
                f"got {short_repr(self.disturbance_channels)}")
        require(self.weight_normalisation in WEIGHT_NORMALISATIONS, self, "weight_normalisation",
                f"must be one of {WEIGHT_NORMALISATIONS}, "
                f"got {short_repr(self.weight_normalisation)}")

    @property
    def horizon_s(self) -> float:
        return self.horizon_steps * self.sample_time_s

    def disturbance_limit(self) -> np.ndarray:
        """Bounds of the disturbance estimate on [dV/dt, dbeta/dt, dr/dt]."""
        return np.array([self.max_disturbance_speed_mps2, self.max_disturbance_sideslip_radps,
                         self.max_disturbance_yaw_rate_radps2])

    @property
    def disturbance_channel_names(self) -> tuple[str, ...]:
        """The observer channels disturbance_channels names, in its order (the one parser
        of the field: validation and the mask read it)."""
        return tuple(c.strip() for c in self.disturbance_channels.split(",") if c.strip())

    def disturbance_mask(self) -> np.ndarray:
        """1.0 for the disturbance channels the observer estimates, 0.0 for the others."""
        chosen = set(self.disturbance_channel_names)
        return np.array([1.0 if c in chosen else 0.0 for c in DISTURBANCE_CHANNELS])


def _check_bounds(s: NmpcSettings) -> None:
    """Upper bounds, each with its reason: values beyond them are typing errors, and some
    would make building the controller take unbounded time or memory."""
    require_range(s, "sample_time_s", 0.0, 0.1, low_open=True, unit="s",
                  why="the controller runs at 10 Hz or faster")
    require(2 <= s.horizon_steps <= 1000, s, "horizon_steps", "must be in [2, 1000]")
    require_range(s, "horizon_s", 0.0, 10.0, low_open=True, unit="s (horizon_steps x "
                  "sample_time_s)", why="the drift's time scales are below 1 s")
    require_range(s, "integrator_substeps", 1, 10, why="each substep is code to build")
    require_range(s, "qp_max_iterations", 1, 1000)
    require_range(s, "qp_tolerance", 0.0, 1.0, low_open=True,
                  why="a relative accuracy of the QP solution")
    # The normalising maxima of the cost (controller.ocp.RESIDUAL_TERMS: w = numerator /
    # maximum^2) have lower bounds: a tiny positive one made the weight infinite or
    # divided by zero. Each floor is far below any setting that means something.
    require_range(s, "max_speed_mps", 1.0, 200.0, unit="m/s",
                  why="V_max normalises the speed error; below 1 m/s it is no top speed")
    require_range(s, "max_sideslip_rad", 0.01, math.pi / 2, unit="rad",
                  why="beta_max normalises the sideslip error; drifts are tenths of a rad")
    require_range(s, "max_steer_wheel_rad", 0.0, 10 * math.pi, low_open=True, unit="rad")
    require_range(s, "max_throttle_pct", 1.0, 100.0, unit="%",
                  why="the pedal's range; it also normalises the throttle-variation cost")
    for name in ("min_stage_throttle_pct", "min_terminal_throttle_pct"):
        require_range(s, name, -100.0, 100.0, unit="%", why="the pedal's range, regeneration")
    require_range(s, "max_steer_rate_radps", 0.01, 100.0, unit="rad/s",
                  why="normalises the steering rate; a wheel slower than 0.01 rad/s is stuck")
    require_range(s, "max_throttle_rate_pctps", 0.1, 1e5, unit="%/s",
                  why="normalises the pedal rate; 0.1 %/s takes 17 min to full throttle")
    for name in ("weight_speed", "weight_sideslip", "weight_steer_rate", "weight_throttle_rate"):
        require_range(s, name, 0.0, 1e9, low_open=True,
                      why="larger weights only scale the QP towards ill-conditioning")
    require_range(s, "weight_front_slip", 0.0, 1e9)
    require_range(s, "front_slip_scale_rad", 1e-3, 1.0, unit="rad",
                  why="normalises the front-slip excess; slip angles are hundredths of a rad")
    require_range(s, "front_slip_limit_fraction", 0.0, 2.0, low_open=True)
    require_range(s, "weight_sideslip_rate", 0.0, 1e9)
    require_range(s, "max_sideslip_rate_radps", 1e-3, 100.0, unit="rad/s",
                  why="normalises the sideslip rate's excess")
    require_range(s, "weight_throttle_variation", 0.0, 1e9)
    require_range(s, "throttle_variation_filter_time_s", 0.0, 100.0, low_open=True, unit="s")
    require_range(s, "weight_yaw_rate", 0.0, 1e9)
    require_range(s, "yaw_rate_scale_radps", 1e-3, 10.0, unit="rad/s",
                  why="normalises the yaw rate's excess")
    require_range(s, "max_yaw_rate_ratio", 0.5, 10.0, unit="- (x mu g / V)",
                  why="below half the grip's yaw rate no drift is left to hold")
    require_range(s, "yaw_rate_horizon_s", 0.0, 10.0, unit="s")
    require_range(s, "disturbance_filter_time_s", 0.0, 1000.0, low_open=True, unit="s")
    require_range(s, "initiation_disturbance_filter_time_s", 0.0, 1000.0, low_open=True,
                  unit="s")
    require_range(s, "initiation_time_s", 0.0, 100.0, unit="s")
    require_range(s, "initiation_min_sideslip_rad", 0.0, 1.5, unit="rad")
    require(len(s.disturbance_channels) <= 100, s, "disturbance_channels", "too long")
    for name, unit in (("max_disturbance_speed_mps2", "m/s^2"),
                       ("max_disturbance_sideslip_radps", "rad/s"),
                       ("max_disturbance_yaw_rate_radps2", "rad/s^2")):
        require_range(s, name, 0.0, 1000.0, low_open=True, unit=unit)


@dataclasses.dataclass(frozen=True)
class SolveInfo:
    """What one RTI step did. The compiled sample is one call: its preparation is not
    timed apart (preparation_ms 0, feedback_ms the whole step); compiled_ms is the time
    inside the C call (0 on the interpreted path)."""

    success: bool
    qp_status: str
    qp_iterations: int
    preparation_ms: float
    feedback_ms: float
    cost: float
    fallback: bool
    compiled_ms: float = 0.0

    @property
    def total_ms(self) -> float:
        return self.preparation_ms + self.feedback_ms


def qp_options(s: NmpcSettings) -> dict:
    tol = s.qp_tolerance
    return {"iter_max": s.qp_max_iterations, "mode": s.qp_mode,
            "warm_start": int(s.qp_warm_start),
            "res_g_max": tol, "res_b_max": tol, "res_d_max": tol, "res_m_max": tol}


class RtiNmpc:
    """Real-Time Iteration NMPC of the velocity-form single-track model."""

    def __init__(self, settings: NmpcSettings | None = None,
                 vehicle: VehicleParams | None = None):
        self.settings = s = settings or NmpcSettings()
        self.vehicle = vehicle or VehicleParams()
        self.ocp = build_ocp(s, self.vehicle)
        self.n = n = self.ocp.n
        self.functions = RtiFunctions(self.ocp, qp_options(s), s.disturbance_mask(),
                                      s.disturbance_filter_time_s, s.disturbance_limit())
        self.failures = 0
        self.solves = 0
        self._observer = s.disturbance_observer
        self._sample = self.library = None
        if s.jit:
            try:
                f = self.functions
                self.library = CompiledLibrary([f.sample, f.prepare, f.qp], "rti_sample",
                                               s.qp_mode)
                self._sample = self.library.functions["rti_sample"]
            except CompilerUnavailable as exc:
                warn_interpreted(str(exc))
        # The controller's state lives in the compiled sample's input buffers (or in arrays
        # of the same layout): X (NX, N+1) and U (NU, N) are column-major views.
        buf = self._sample.inputs if self._sample else {
            "x": np.zeros(NX), "X": np.zeros(NX * (n + 1)), "U": np.zeros(NU * n),
            "ref": np.zeros(2), "p": np.zeros(NP), "x_prev": np.zeros(NX),
            "u_prev": np.zeros(NU), "on": np.zeros(1)}
        self._buf = buf
        self._X = buf["X"].reshape(n + 1, NX).T
        self._U = buf["U"].reshape(n, NU).T
        self._ref, self._p = buf["ref"], buf["p"]
        self._d = self._p[:ND]  # views: the disturbance and the axle frictions of p
        self._mu = self._p[ND:THROTTLE_ANCHOR]
        # friction_rate_change's function, built here so that its first use mid-drift does
        # not wait for a compiler
        xi, mu, mu_new = ca.SX.sym("xi", NX), ca.SX.sym("mu", 2), ca.SX.sym("mu_new", 2)
        f = ode_function_with_friction(self.vehicle)
        change = f(xi, ca.DM.zeros(NU), mu_new)[:ND] - f(xi, ca.DM.zeros(NU), mu)[:ND]
        self._rate_change = buffered_call(
            ca.Function("friction_rate_change", [xi, mu, mu_new], [change]), s.jit)
        self._p[:] = nominal_parameters(self.vehicle)
        self._has_last = False  # (x_prev, u_prev) hold the previous sample's state and u0
        self._samples_since_reset = 0  # the initiation's clock
        # the observer's gain on its update in the initiation: never slower than the hold
        self._initiation_gain = max(
            1.0, s.disturbance_filter_time_s / s.initiation_disturbance_filter_time_s)
        self._qp = None
        self._ready = False
        self.last_info: SolveInfo | None = None  # of the last step()
        # the plan at every sample k Ts of the horizon, for consumers that expect that spacing
        self._sample_times = np.arange(s.horizon_steps + 1) * s.sample_time_s
        self._at_samples = interpolation_matrices(self.ocp.node_times_s, self._sample_times)

    # --------------------------------------------------------------- running
    @property
    def disturbance(self) -> np.ndarray:
        """Estimated disturbance on [dV/dt, dbeta/dt, dr/dt] (zero without the observer); a
        copy, as the buffer behind it changes every sample."""
        return self._d.copy()

    @disturbance.setter
    def disturbance(self, value) -> None:
        self._d[:] = value

    @property
    def parameters(self) -> np.ndarray:
        """The model's parameters p (controller.ocp: disturbance, frictions, anchor), a copy."""
        return self._p.copy()

    @property
    def friction(self) -> np.ndarray:
        """The prediction model's [mu_front, mu_rear] (the vehicle's until set)."""
        return self._mu.copy()

    def set_friction(self, mu_front: float, mu_rear: float) -> None:
        """The axle frictions the next samples predict with (an online estimate,
        controller.friction); kept across reset()."""
        mf, mr = float(mu_front), float(mu_rear)  # floats: the check in ~1 us, not ~30
        if not (math.isfinite(mf) and math.isfinite(mr) and mf > 0 and mr > 0):
            raise StateError(f"NMPC friction must be finite and > 0, got {[mf, mr]}")
        self._mu[0], self._mu[1] = mf, mr

    def friction_rate_change(self, mu_front: float, mu_rear: float) -> np.ndarray:
        """f(x; mu_new) - f(x; mu) on [V', beta', r']: how much the model's rates at the
        state the next prediction starts from (the previous sample's) would move if the
        axle frictions became (mu_front, mu_rear); zeros before the first step."""
        if not self._has_last:
            return np.zeros(ND)
        call, (x_in, mu_in, mu_new), (out,) = self._rate_change
        x_in[:] = self._buf["x_prev"]
        mu_in[:] = self._mu
        mu_new[0], mu_new[1] = mu_front, mu_rear
        call()
        return out.copy()

    def set_throttle_anchor(self, throttle_pct: float) -> None:
        """The throttle the throttle-variation cost pulls the plans towards (%)."""
        if not math.isfinite(throttle_pct):
            raise StateError(f"NMPC throttle anchor must be finite, got {throttle_pct}")
        self._p[THROTTLE_ANCHOR] = throttle_pct

    def reset(self, state, reference) -> None:
        """Start from a measured state: guess = rollout with zero rates."""
        x0 = self._checked_state(state)
        self._d[:] = 0.0
        self._has_last = False
        self._samples_since_reset = 0
        self._U[:] = 0.0
        self._X[:] = self._simulate(x0, self._U)
        self.set_reference(*reference)
        self._ready = True

    def set_reference(self, speed_ref_mps: float, sideslip_ref_rad: float) -> None:
        v, b = float(speed_ref_mps), float(sideslip_ref_rad)  # floats: ~1 us, not ~7
        if not (math.isfinite(v) and math.isfinite(b)):
            raise StateError(f"NMPC reference is not finite: {[v, b]}")
        self._ref[0], self._ref[1] = v, b

    @property
    def predicted_states(self) -> np.ndarray:
        """The current plan's states at the samples k Ts, k = 0..horizon_steps, shape
        (horizon_steps + 1, 5): linear between the shooting nodes (plan_states)."""
        return (self._X @ self._at_samples[0]).T

    @property
    def predicted_inputs(self) -> np.ndarray:
        """The plan's inputs over the samples k Ts, k < horizon_steps, shape (horizon_steps, 2)."""
        return (self._U @ self._at_samples[1][:, :-1]).T

    @property
    def predicted_times_s(self) -> np.ndarray:
        """Times of the rows of predicted_states from now: k Ts."""
        return self._sample_times.copy()  # (made once: the settings are frozen)

    @property
    def plan_states(self) -> np.ndarray:
        """The plan as solved: states at the shooting nodes plan_times_s, shape (N+1, 5)."""
        return self._X.T.copy()

    @property
    def plan_inputs(self) -> np.ndarray:
        """Inputs held over the shooting intervals, shape (N, 2)."""
        return self._U.T.copy()

    @property
    def plan_times_s(self) -> np.ndarray:
        """Times of the shooting nodes from now (the non-uniform grid), shape (N+1,)."""
        return self.ocp.node_times_s

    def step(self, state) -> tuple[np.ndarray, SolveInfo]:
        """[observe +] prepare + feedback + shift: one sample (what a loop calls)."""
        t0 = time.perf_counter()
        x = self._checked_state(state)
        self._require_reset()
        if self._sample is None:
            return self._step_interpreted(x, t0)
        buf, out = self._buf, self._sample.outputs
        buf["x"][:] = x
        buf["on"][0] = self._observer_gain(x)
        if not self._has_last:
            buf["x_prev"][:] = x  # unused (on = 0) but finite
        t1 = time.perf_counter()
        rc = self._sample()
        call_ms = 1e3 * (time.perf_counter() - t1)
        self.solves += 1
        ok = rc == 0 and math.isfinite(out["plan_sum"][0])
        if ok:
            u0 = out["u0"].copy()
            cost = float(out["cost"][0])
            buf["X"][:] = out["X_next"]
            buf["U"][:] = out["U_next"]
            self._p[:] = out["p_new"]
        else:
            f = self.functions
            self._p[:] = np.asarray(f.observe(x, buf["x_prev"], buf["u_prev"], self._p,
                                              buf["on"][0])).ravel()
            cost = float(f.cost(self._X, self._U, self._ref, self._p))
            u0 = self._fall_back(x)
            self.shift()
        self._remember(x, u0)
        total_ms = 1e3 * (time.perf_counter() - t0)
        self.last_info = SolveInfo(ok, str(self._sample.qp_status), self._sample.qp_iterations,
                                   0.0, total_ms, cost, not ok, call_ms)
        return u0, self.last_info

    def _step_interpreted(self, x, t0: float) -> tuple[np.ndarray, SolveInfo]:
        self.observe(x)
        prep_ms = self.prepare()
        u0, info = self.feedback(x)
        self.shift()
        self.last_info = dataclasses.replace(info, preparation_ms=prep_ms)
        return u0, self.last_info

    def observe(self, state) -> None:
        """Offset-free option: update the disturbance estimate from the one-step prediction
        error of the previous sample, low-pass filtered with disturbance_filter_time_s."""
        x = np.asarray(state, dtype=float)
        gain = self._observer_gain(x)
        if gain == 0.0:
            return
        b = self._buf
        self._p[:] = np.asarray(self.functions.observe(
            x, b["x_prev"], b["u_prev"], self._p, gain)).ravel()

    def _observer_gain(self, x) -> float:
        """The observer's update gain at this sample: 0 off (or nothing to compare with),
        the initiation's gain while it lasts, the car slides and the yaw estimate is not
        against the rotation (NmpcSettings), else 1."""
        if not self._observer or not self._has_last:
            return 0.0
        s = self.settings
        if (self._initiation_gain > 1.0
                and self._samples_since_reset * s.sample_time_s < s.initiation_time_s - 1e-9
                and abs(x[1]) >= s.initiation_min_sideslip_rad
                and self._d[2] * x[2] >= 0.0):
            return self._initiation_gain
        return 1.0

    def prepare(self) -> float:
        """Preparation phase: linearise around the current guess; returns its time in ms."""
        self._require_reset()
        t0 = time.perf_counter()
        a, rhs, g, lbx, ubx, cost, h = self.functions.prepare(self._X, self._U, self._ref,
                                                              self._p)
        self._qp = {"a": a, "rhs": rhs, "g": g, "lbx": np.asarray(lbx).ravel(),
                    "ubx": np.asarray(ubx).ravel(), "cost": float(cost), "h": h}
        return 1e3 * (time.perf_counter() - t0)

    def feedback(self, state) -> tuple[np.ndarray, SolveInfo]:
        """Feedback phase: insert the measured state, solve the QP, return (u_0, info).
        The state and u_0 are kept for the next sample's observe()."""
        x0 = self._checked_state(state)
        if self._qp is None:
            raise RuntimeError("feedback() called before prepare()")
        t0 = time.perf_counter()
        qp, f = self._qp, self.functions
        lbx, ubx = qp["lbx"], qp["ubx"]
        lbx[:NX] = ubx[:NX] = (x0 - self._X[:, 0]) / STATE_SCALE
        sol = f.solver(h=qp["h"], g=qp["g"], a=qp["a"], lba=qp["rhs"], uba=qp["rhs"],
                       lbx=lbx, ubx=ubx)
        stats = f.solver.stats()
        ok = bool(stats.get("success", False))
        self.solves += 1
        if ok:
            x_new, u_new, u0 = (np.asarray(v) for v in f.expand(self._X, self._U, sol["x"]))
            ok = bool(np.isfinite(x_new).all() and np.isfinite(u_new).all())
        if ok:
            self._X[:] = x_new
            self._U[:] = u_new
            u0 = u0.ravel()
        else:
            u0 = self._fall_back(x0)
        # what the next observe() compares its measurement with
        self._remember(x0, u0)
        feedback_ms = 1e3 * (time.perf_counter() - t0)
        info = SolveInfo(success=ok, qp_status=str(stats.get("return_status", "unknown")),
                         qp_iterations=int(stats.get("iter_count", -1)),
                         preparation_ms=0.0, feedback_ms=feedback_ms, cost=qp["cost"],
                         fallback=not ok)
        self._qp = None
        return u0, info

    def shift(self) -> None:
        """Move the plan one sample forward (warm start for the next preparation)."""
        x_s, u_s = self.functions.shift(self._X, self._U, self._p)
        self._X[:] = np.asarray(x_s)
        self._U[:] = np.asarray(u_s)

    # --------------------------------------------------------------- helpers
    def _fall_back(self, x0: np.ndarray) -> np.ndarray:
        """A failed QP: the previous plan (already shifted) applies, re-simulated from x0."""
        self.failures += 1
        u0 = np.clip(self._U[:, 0], self.ocp.input_lower, self.ocp.input_upper)
        self._X[:] = self._simulate(x0, self._U)
        return u0

    def _remember(self, x: np.ndarray, u0: np.ndarray) -> None:
        self._buf["x_prev"][:] = x
        self._buf["u_prev"][:] = u0
        self._has_last = True
        self._samples_since_reset += 1

    def _require_reset(self) -> None:
        if not self._ready:
            raise RuntimeError("reset() the NMPC with a measured state and a reference first")

    def _simulate(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        traj = np.asarray(self.functions.rollout(x0, U, self._p))
        return np.concatenate([x0[:, None], traj], axis=1)

    def _checked_state(self, state) -> np.ndarray:
        x = np.asarray(state, dtype=float).reshape(-1)
        if x.shape != (NX,):
            raise StateError(f"NMPC state must have {NX} entries [V, beta, r, delta_c, tau_c]")
        speed, sideslip = float(x[0]), float(x[1])
        if not math.isfinite(x.sum()):
            raise StateError(f"NMPC state is not finite: {x.tolist()}")
        if speed < MIN_SPEED_MPS:
            raise StateError(
                f"speed {speed:.3f} m/s is below {MIN_SPEED_MPS} m/s: the single-track model "
                "is singular near standstill"
            )
        if abs(sideslip) >= math.pi / 2:
            raise StateError(f"|sideslip| {abs(sideslip):.3f} rad >= pi/2: outside the model")
        return x
