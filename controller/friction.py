"""Online estimate of each axle's friction for the prediction model (not in the paper).

The drift equilibrium at a requested (V, beta) moves with the tyre-road friction, and
the NMPC's single-track model has one mu from Table I. This extended Kalman filter
estimates [mu_front, mu_rear] from the one-sample prediction error of that same model
(controller.model, with the commands the plant actually held over the sample) and the
NMPC predicts with the estimate (RtiNmpc.set_friction).

    theta_k = theta_{k-1} + w,        w ~ N(0, q^2 Ts)    (mu drifts slowly, or steps)
    y_k = Phi(xi_{k-1}, 0, [d, theta], Ts)[V, beta, r] + v,  v ~ N(0, R)

H = d Phi / d theta comes from the same CasADi model. An axle's friction is updated
only while the model has that axle near saturation (|tan alpha| above
`saturation_gate` of the Fiala saturation slip): below, Fiala's force hardly depends
on mu, and the filter would turn any other model error (a stiffer tyre, load
transfer) into a large, wrong change of mu. Outside the gate the estimate stays put.

What "mu" means here: the friction that makes the model's axle forces match the
car's. On a car whose tyres differ from Fiala's (stiffer, load transfer, combined
slip of another shape) it is an effective value, not the road's. docs/design-choices.md.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from controller.compiled import buffered_call
from controller.floats import clip, hypot
from controller.model import NU, NX, front_lateral_force, rear_axle_capacity, slip_angles
from controller.ocp import ND, NP, interval_step_function
from controller.tyre import saturation_slip_tangent
from controller.validation import check_fields, require, require_range, short_repr
from controller.vehicle import VehicleParams

ESTIMATOR_METHODS = ("lateral", "ekf")


@dataclasses.dataclass(frozen=True)
class FrictionEstimatorSettings:
    """The `[estimator]` section of a scenario.

    | field | unit | meaning |
    | --- | --- | --- |
    | friction_adaptation | - | estimate [mu_f, mu_r] online, predict with it (false: Table I) |
    | random_walk_per_sqrt_s | 1/sqrt(s) | how fast mu may change (process noise) |
    | prior_std | - | initial uncertainty of mu around the vehicle's friction_coefficient |
    | error_speed_mps | m/s | std of the one-sample prediction error of V (noise + model) |
    | error_sideslip_rad, error_yaw_rate_radps | rad, rad/s | the same for beta and r |
    | min_friction, max_friction | - | the estimate's bounds |
    | saturation_gate | - | an axle's mu is updated while |tan alpha| / tan alpha_sat exceeds this |
    | method | - | "lateral" (one road mu from the lateral acceleration, below) or "ekf" |
    | lateral_time_constant_s | s | how fast the lateral estimate follows its measurement |
    | lateral_gate_g | - | learn while d(a_y)/d(mu) of the model exceeds this x g |
    | lateral_min_sideslip_rad | rad | ... and the measured |beta| exceeds this (a slide) |
    | lateral_max_rate_per_s | 1/s | bound of the estimate's rate of change (rising) |
    | lateral_fall_time_constant_s, lateral_max_fall_rate_per_s | s, 1/s | the same, falling |
    | lateral_smoothing_s | s | low-pass of the Newton step before that bound (sensor noise) |
    | lateral_max_sideslip_rate_radps | rad/s | learn only while abs(d beta/dt) is below this |
    | lateral_floor_margin | - | mu >= abs(a) / (margin g) at every sample (a: the car's) |
    | lateral_floor_smoothing_s | s | low-pass of the measured acceleration for that floor |
    | lateral_deadband | - | the model keeps the vehicle's mu while the estimate is this close |
    | hand_over_disturbance | - | a friction change takes what it explains out of the disturbance |
    """

    # On (not in the paper; `paper`: off), the lateral method: on a wet road (mu x 0.6)
    # CommonRoad holds 0.053 rad instead of 0.106, double-track 0.032 instead of 0.069,
    # single-track 0.025 instead of 0.051, MuJoCo 0.031 instead of 0.040 with its 5.7 rad
    # wheel saw gone; drift-v1 matrix 23 of 36 instead of 21, no cell lost. Cost: the MuJoCo
    # Monte-Carlo holds 18 of the first 30 draws instead of 19 (docs/results/road-changes.md)
    friction_adaptation: bool = True
    random_walk_per_sqrt_s: float = 0.1
    prior_std: float = 0.2
    error_speed_mps: float = 0.02
    error_sideslip_rad: float = 0.004
    error_yaw_rate_radps: float = 0.01
    min_friction: float = 0.2
    max_friction: float = 2.0
    saturation_gate: float = 0.7
    # "lateral", not the EKF, when adaptation is on: the EKF's yaw channel reads the model's
    # other errors and the wheel spin-up as friction (MuJoCo paper-drift 0.148, CommonRoad
    # 0.270 rad with it)
    method: str = "lateral"
    lateral_time_constant_s: float = 1.0
    lateral_gate_g: float = 0.5
    lateral_min_sideslip_rad: float = 0.1
    lateral_max_rate_per_s: float = 0.5
    # Falling faster than rising: a friction the model over-estimates spins the car (the
    # plans trust grip that is not there, e.g. mu x 0.5: the rear lets go within 1 s of the
    # throttle step), one it under-estimates only makes the plans lift more. 0.3 s, 2 /s.
    lateral_fall_time_constant_s: float = 0.3
    lateral_max_fall_rate_per_s: float = 2.0
    lateral_smoothing_s: float = 0.2
    # Quasi-steady only: while a slide builds or is caught (beta moving at 0.5-0.8 rad/s)
    # the model's forces are wrong for reasons other than mu (the rear's force falling as
    # it lets go, wheel spin); on a Monte-Carlo MuJoCo draw that initiation read as mu
    # falling 1.0 -> 0.21 in 0.4 s, where the estimate then stuck. 0.3 rad/s: a held
    # drift's beta moves by less than 0.1 rad/s.
    lateral_max_sideslip_rate_radps: float = 0.3
    # A physical floor: the tyres cannot accelerate the car by more than mu g (about; a
    # combined-slip tyre peaks up to ~1.1 mu F_z, CommonRoad's), so mu >= |a| / (1.1 g)
    # at any time, a bound that lifts an estimate a transient pushed too low.
    lateral_floor_margin: float = 1.1
    lateral_floor_smoothing_s: float = 0.5
    # The prediction model keeps Table I's mu until the estimate is evidently off: on a dry
    # road the effective friction the estimate finds wanders with the car and the request
    # (MuJoCo 0.95-1.03, CommonRoad 0.98-0.99, double-track 0.88-0.92), and following
    # those few hundredths changed the MuJoCo car's response to a new request (settling
    # 3.17 s instead of 0.8). Within 0.06 of the vehicle's mu the model uses it; from 0.12
    # on the estimate itself; linear (continuous) in between.
    lateral_deadband: float = 0.06
    # Not in the paper: the part of the disturbance observer's estimate that a change of
    # the friction estimate explains is taken out of it (drift_testbed.controllers.assisted,
    # docs/design-choices.md)
    hand_over_disturbance: bool = True

    def __post_init__(self) -> None:
        check_fields(self)
        require_range(self, "random_walk_per_sqrt_s", 0.0, 10.0, low_open=True)
        require_range(self, "prior_std", 0.0, 10.0, low_open=True)
        # the squares of these are the EKF's measurement covariance R; its innovation
        # covariance H P H' has rank 2 (two frictions, three outputs), so a tiny R made
        # the 3 x 3 inverse singular. 1e-4 is far below any sensor's noise (defaults 0.004-0.02)
        for name in ("error_speed_mps", "error_sideslip_rad", "error_yaw_rate_radps"):
            require_range(self, name, 1e-4, 10.0,
                          why="the EKF's innovation covariance needs it; no sensor is so exact")
        require_range(self, "min_friction", 0.0, 3.0, low_open=True)
        require_range(self, "max_friction", 0.0, 3.0, low_open=True)
        require(self.min_friction < self.max_friction, self, "min_friction",
                "must be < max_friction")
        require_range(self, "saturation_gate", 0.0, 1.0)
        require(self.method in ESTIMATOR_METHODS, self, "method",
                f"must be one of {ESTIMATOR_METHODS}, got {short_repr(self.method)}")
        require_range(self, "lateral_time_constant_s", 0.0, 100.0, low_open=True, unit="s")
        require_range(self, "lateral_gate_g", 0.0, 2.0, low_open=True)
        require_range(self, "lateral_min_sideslip_rad", 0.0, 1.0, unit="rad")
        require_range(self, "lateral_max_rate_per_s", 0.0, 100.0, low_open=True, unit="1/s")
        require_range(self, "lateral_fall_time_constant_s", 0.0, 100.0, low_open=True, unit="s")
        require_range(self, "lateral_max_fall_rate_per_s", 0.0, 100.0, low_open=True,
                      unit="1/s")
        require_range(self, "lateral_smoothing_s", 0.0, 10.0, unit="s")
        require_range(self, "lateral_max_sideslip_rate_radps", 0.0, 100.0, low_open=True,
                      unit="rad/s")
        require_range(self, "lateral_floor_margin", 1.0, 10.0)
        require_range(self, "lateral_floor_smoothing_s", 0.0, 10.0, low_open=True, unit="s")
        require_range(self, "lateral_deadband", 0.0, 1.0)


def make_friction_estimator(settings: FrictionEstimatorSettings, vehicle: VehicleParams,
                            sample_time_s: float, compiled: bool = False):
    """The estimator `settings.method` names (both have update(), hold(), reset());
    compiled: the lateral estimate's prediction as C (LateralFrictionEstimator)."""
    if settings.method == "lateral":
        return LateralFrictionEstimator(settings, vehicle, sample_time_s, compiled)
    return FrictionEstimator(settings, vehicle, sample_time_s)


class FrictionEstimator:
    """EKF on theta = [mu_front, mu_rear]; update() once per controller sample."""

    def __init__(self, settings: FrictionEstimatorSettings, vehicle: VehicleParams,
                 sample_time_s: float):
        self.settings = s = settings
        self.vehicle = vehicle
        self.sample_time_s = sample_time_s
        step = interval_step_function(vehicle, 1)
        xi, p = ca.SX.sym("xi", NX), ca.SX.sym("p", NP)
        y = step(xi, ca.DM.zeros(NU), p, sample_time_s)[:ND]
        mu = p[ND:ND + 2]
        self._predict = ca.Function("friction_prediction", [xi, p],
                                    [y, ca.jacobian(y, mu), saturation(xi, mu, vehicle)])
        self._q = s.random_walk_per_sqrt_s**2 * sample_time_s * np.eye(2)
        self._r = np.diag([s.error_speed_mps, s.error_sideslip_rad,
                           s.error_yaw_rate_radps]) ** 2
        self.reset()

    def reset(self) -> None:
        mu = self.vehicle.friction_coefficient
        self.theta = np.array([mu, mu])
        self.covariance = self.settings.prior_std**2 * np.eye(2)
        self._prev: np.ndarray | None = None
        self.learning = False  # an axle's gate was open at the last update

    def update(self, measured, disturbance=None) -> np.ndarray:
        """New measurement [V, beta, r]; returns [mu_f, mu_r]. The previous sample's state
        and held commands (hold()) are what the model predicts from."""
        y = np.asarray(measured, dtype=float)[:ND]
        if self._prev is not None:
            d = np.zeros(ND) if disturbance is None else np.asarray(disturbance, float)
            p = np.concatenate([d, self.theta, [0.0]])  # the anchor: cost only
            pred, h, sat = (np.asarray(v) for v in self._predict(self._prev, p))
            pred = pred.ravel()
            open_ = sat.ravel() > self.settings.saturation_gate
            self.learning = bool(open_.any())
            h = h * open_  # gated axles: no update
            cov = self.covariance + self._q
            innovation = y - pred
            s_mat = h @ cov @ h.T + self._r
            gain = cov @ h.T @ np.linalg.inv(s_mat)
            theta = self.theta + gain @ innovation
            lo, hi = self.settings.min_friction, self.settings.max_friction
            self.theta = np.clip(theta, lo, hi)
            # Joseph form: stays symmetric positive definite
            ikh = np.eye(2) - gain @ h
            self.covariance = ikh @ cov @ ikh.T + gain @ self._r @ gain.T
        return self.theta.copy()

    def hold(self, measured, steer_wheel_rad: float, throttle_pct: float) -> None:
        """The state the next prediction starts from: this sample's measurement and the
        commands (steering-wheel angle, throttle) the plant holds over the sample."""
        self._prev = np.array([*np.asarray(measured, float)[:ND], steer_wheel_rad,
                               throttle_pct])

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))


def saturation(xi, mu, vp: VehicleParams):
    """[|tan alpha_f| / tan alpha_sf, |tan alpha_r| / tan alpha_sr] of the model at the
    velocity-form state xi with axle frictions mu: 1 where Fiala's force saturates."""
    speed, sideslip, yaw_rate, steer_wheel, throttle = (xi[i] for i in range(NX))
    fxr = vp.motor.rear_force_n(throttle, speed)
    delta = vp.steering_ratio * steer_wheel
    alpha_f, tan_r = slip_angles(speed, sideslip, yaw_rate, delta, vp)
    tan_f = ca.tan(alpha_f)
    rear_max = rear_axle_capacity(front_lateral_force(alpha_f, mu[0], vp), delta, fxr, mu[1],
                                  vp)[1]
    sat_f = saturation_slip_tangent(vp.front_cornering_stiffness_npr,
                                    mu[0] * vp.static_front_axle_load_n)
    sat_r = saturation_slip_tangent(vp.rear_cornering_stiffness_npr, rear_max)
    return ca.vertcat(ca.fabs(tan_f) / sat_f, ca.fabs(tan_r) / sat_r)


# The steadiness gate's d beta / dt is smoothed over 0.1 s: short enough that a slide
# building at 0.6 rad/s from beta ~ 0 has closed the gate by the time |beta| reaches the
# 0.1 rad sideslip gate (0.2 s would let the first 0.1 s through), long enough that 0.01
# rad of beta noise (0.14 rad/s after it) does not close it in a held drift.
STEADINESS_FILTER_S = 0.1


class LateralFrictionEstimator:
    """One road friction mu (both axles) from the car's lateral acceleration in a slide.

    Why the lateral channel alone: with both axles at their limit the car's lateral force
    is about mu times the total load, and the total load is m g whatever the load
    transfer does between the axles, so the lateral acceleration measures the road's mu
    and little else. The yaw moment (how the force splits between the axles) carries the
    model's other errors (load transfer, stiffness, the open differential), which the
    EKF on [mu_f, mu_r] read as friction; here they are left to the disturbance observer.

    Every sample: the one-sample prediction of beta from the previous measurement and the
    held commands, with no disturbance and mu for both axles, gives the error rate
    e = (beta - beta_pred) / Ts (= the lateral-acceleration error / V) and its sensitivity
    s = d e / d mu. While the model's lateral force depends on mu (s V >= lateral_gate_g g:
    the axles are saturated) and the car slides (|beta| >= lateral_min_sideslip_rad, so
    that the wheel spin-up before the slide, where the rear grips longer than the model
    expects, is not read as friction), mu moves towards the Newton step e / s with the
    time constant lateral_time_constant_s, at most lateral_max_rate_per_s (falling: the
    lateral_fall_* pair, quicker, as an over-estimate spins the car). Outside the gate
    it stays. The step is first low-pass filtered over lateral_smoothing_s: e is a
    difference of two noisy beta samples (0.01 rad of noise is a Newton step of ~2.7 per
    sample at 17 m/s), which the smoothing sums into a telescoping series before the rate
    bound; clipped raw, the noise would swamp the bound and slow the estimate fivefold.
    """

    def __init__(self, settings: FrictionEstimatorSettings, vehicle: VehicleParams,
                 sample_time_s: float, compiled: bool = False):
        """compiled: the prediction as C (one small library per vehicle and sample time,
        cached), as the controller asks when its NMPC is compiled; else CasADi's virtual
        machine, with the same numbers (tests/test_fast_paths_archive.py)."""
        self.settings = settings
        self.vehicle = vehicle
        self.sample_time_s = ts = sample_time_s
        step = interval_step_function(vehicle, 1)
        xi, mu = ca.SX.sym("xi", NX), ca.SX.sym("mu")
        beta = step(xi, ca.DM.zeros(NU), ca.vertcat(ca.DM.zeros(ND), mu, mu, 0.0), ts)[1]
        self._predict_function = ca.Function("lateral_friction_prediction", [xi, mu],
                                             [beta, ca.jacobian(beta, mu)])
        # on buffers: the same Function, ~20 us a sliding sample instead of ~90 us on the
        # virtual machine; compiled, ~2 us
        self._predict, (self._xi, self._mu_in), (self._beta_pred, self._beta_sens) = (
            buffered_call(self._predict_function, compiled))
        # Python floats, not numpy 2-vectors, for the per-sample arithmetic below (the
        # same operations in the same order; tests/test_fast_paths.py pins them)
        self._steady_gain = min(1.0, ts / STEADINESS_FILTER_S)
        self._floor_gain = min(1.0, ts / settings.lateral_floor_smoothing_s)
        self.reset()

    def reset(self) -> None:
        self.mu = self.vehicle.friction_coefficient
        self.learning = False
        self._error = self._sens = 0.0  # smoothed error rate and its sensitivity to mu
        self._beta_rate = 0.0  # smoothed d beta / dt (the steadiness gate)
        self._accel = (0.0, 0.0)  # smoothed [dV/dt, V (d beta/dt + r)] (the floor)
        self.floor = 0.0
        self._prev: tuple[float, ...] | None = None  # [V, beta, r, steer, throttle]

    @property
    def theta(self) -> np.ndarray:
        """What the prediction model uses on both axles: the estimate, or the vehicle's mu
        while the estimate is within lateral_deadband of it (continuous beyond)."""
        return np.full(2, self._used())

    def _used(self) -> float:
        """theta's value (a float)."""
        nominal, band = self.vehicle.friction_coefficient, self.settings.lateral_deadband
        d = self.mu - nominal
        used = d if abs(d) >= 2 * band else math.copysign(2 * max(abs(d) - band, 0.0), d)
        return nominal + used

    def update(self, measured, disturbance=None) -> tuple[float, float]:
        """New measurement [V, beta, r]; returns (mu, mu), theta's values (disturbance:
        unused, the estimate explains the model's own error)."""
        s, ts = self.settings, self.sample_time_s
        y = (float(measured[0]), float(measured[1]), float(measured[2]))
        self.learning = sliding = False
        if self._prev is not None:
            self._track_acceleration(y)
            # outside a slide the model is not evaluated at all
            sliding = abs(y[1]) >= s.lateral_min_sideslip_rad
        if sliding:
            self._xi[:] = self._prev
            self._mu_in[0] = self.mu
            self._predict()
            pred, sens = float(self._beta_pred[0]), float(self._beta_sens[0])
            rate_error, rate_sens = (y[1] - pred) / ts, sens / ts
            # the error and its sensitivity are smoothed apart and divided after: their
            # noise is correlated (both depend on the held, noisy beta), and the mean of
            # the ratio would carry that correlation as a bias (0.08 at 0.01 rad). They are
            # smoothed through the whole slide, so that the steadiness gate's closing and
            # opening does not restart the filter from one noisy sample.
            smooth = 1.0 if s.lateral_smoothing_s == 0 else min(1.0, ts / s.lateral_smoothing_s)
            if self._sens == 0.0:
                self._error, self._sens = rate_error, rate_sens
            self._error += smooth * (rate_error - self._error)
            self._sens += smooth * (rate_sens - self._sens)
            self.learning = (abs(self._beta_rate) <= s.lateral_max_sideslip_rate_radps
                             and abs(self._sens) * max(y[0], 1.0)
                             >= s.lateral_gate_g * self.vehicle.gravity_mps2)
        if self.learning:
            step = self._error / self._sens
            if step >= 0:
                change = min(step * ts / s.lateral_time_constant_s,
                             s.lateral_max_rate_per_s * ts)
            else:
                change = max(step * ts / s.lateral_fall_time_constant_s,
                             -s.lateral_max_fall_rate_per_s * ts)
            mu = clip(self.mu + change, s.min_friction, s.max_friction)
            # what the step already took out of the error: without it the smoothing's lag
            # overshoots a fall by 14 % of the step (1.0 -> 0.6: 0.545)
            self._error -= self._sens * (mu - self.mu)
            self.mu = mu
        if not sliding:
            self._error = self._sens = 0.0
        self.mu = float(min(max(self.mu, self.floor), s.max_friction))
        used = self._used()
        return used, used

    def _track_acceleration(self, y: tuple[float, float, float]) -> None:
        """Smoothed d beta / dt and the car's acceleration from this and the previous
        measurement, and the floor it sets on mu."""
        s, ts, prev = self.settings, self.sample_time_s, self._prev
        beta_rate = (y[1] - prev[1]) / ts
        self._beta_rate += self._steady_gain * (beta_rate - self._beta_rate)
        accel = ((y[0] - prev[0]) / ts,
                 0.5 * (y[0] + prev[0]) * (beta_rate + 0.5 * (y[2] + prev[2])))
        k, (a0, a1) = self._floor_gain, self._accel
        self._accel = (a0 + k * (accel[0] - a0), a1 + k * (accel[1] - a1))
        self.floor = hypot(*self._accel) / (s.lateral_floor_margin
                                            * self.vehicle.gravity_mps2)

    def hold(self, measured, steer_wheel_rad: float, throttle_pct: float) -> None:
        """The state the next prediction starts from (as FrictionEstimator.hold)."""
        self._prev = (float(measured[0]), float(measured[1]), float(measured[2]),
                      float(steer_wheel_rad), float(throttle_pct))
