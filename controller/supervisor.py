"""Activation / deactivation supervisor and the by-wire mappings (paper Sec. III-A, III-B).

Modes:
- DRIVER: the driver's wheel and pedal go straight to the actuators.
- ACTIVE: the NMPC drives (steer-by-wire delta_w = delta_c, drive-by-wire tau = tau_c);
  the driver's wheel sets beta_ref = kappa_beta * delta_d, V_ref is frozen at activation.
- HANDOVER: after the deactivation condition held for the dwell time, authority
  returns to the driver along a linear blend over `handover_time_s`
  (applied = (1 - w) * controller + w * driver, w: 0 -> 1); the NMPC keeps
  running meanwhile so its share stays stabilising.

Activation (eq. in Sec. III-A): |r| > lambda * r_ss,max and tau_d >= full throttle, with
    r_ss,max = a_y,ss,max / (V cos beta),
    a_y,ss,max = min(mu g, (a + b) / (a m) * sqrt((mu F_z,r)^2 - F_xr^2)),
F_xr being the rear force the driver's pedal asks for (motor map at the current
speed), passed through the same friction-limit saturation as the model so the
sqrt stays real when the motor can out-pull the tyres. Using |r| makes
right-hand drifts the mirror image of left-hand ones.

Deactivation: |delta_d| <= tol, tau_d <= tol and |beta| <= tol held for
`deactivation_dwell_s` (paper: "for a duration Delta t"; its value is ours).
The beta of that test is low-pass filtered (`deactivation_filter_time_s`): with
sensor noise of 0.01 rad the raw value leaves a 0.02 rad band often enough that
a straight-driving car would never be released.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import casadi as ca

from controller.compiled import ScalarFunction
from controller.tyre import friction_circle_lateral_capacity, saturate_longitudinal_force
from controller.validation import check_fields, require, require_range
from controller.vehicle import VehicleParams


class Mode(enum.Enum):
    DRIVER = "driver"
    ACTIVE = "active"
    HANDOVER = "handover"


@dataclasses.dataclass(frozen=True)
class SupervisorSettings:
    """| field | unit | meaning |
    | --- | --- | --- |
    | activation_lambda | - | lambda, activation sensitivity (paper: 0.9) |
    | full_throttle_pct | % | pedal position that counts as full throttle (paper: 100) |
    | sideslip_gain | rad/rad | kappa_beta: beta_ref = kappa_beta * delta_d (paper: -1/5) |
    | deactivation_dwell_s | s | Delta t the deactivation condition must hold |
    | deactivation_steer_tol_rad | rad | |delta_d| counted as zero (steering wheel) |
    | deactivation_throttle_tol_pct | % | tau_d counted as released |
    | deactivation_sideslip_tol_rad | rad | |beta| counted as approximately zero |
    | deactivation_filter_time_s | s | time constant of the beta low-pass used for that test |
    | deactivation_grip_sideslip_rad | rad | ... or up to this with the sign of r (a grip turn) |
    | handover_time_s | s | duration of the linear blend back to the driver |
    | sideslip_ref_rate_radps | rad/s | beta_ref rate limit from beta at activation (0: step) |
    """

    activation_lambda: float = 0.9
    full_throttle_pct: float = 100.0
    sideslip_gain: float = -0.2
    # 1 s of straight driving with beta within 1.1 deg: long enough that a car still
    # swinging through zero sideslip is not released, short enough to be unnoticed.
    deactivation_dwell_s: float = 1.0
    deactivation_steer_tol_rad: float = 0.05
    deactivation_throttle_tol_pct: float = 1.0
    deactivation_sideslip_tol_rad: float = 0.02
    deactivation_filter_time_s: float = 0.2
    # Not in the paper: a car turning on its grip, beta with the sign of r (a drift's is
    # against it) up to 0.05 rad, counts as approximately zero sideslip too. Otherwise a car
    # that settles into a grip turn after the wheel is centred is never handed back: the
    # NMPC tracks only V and beta, so a turn at beta ~ 0 is as good as a straight line to
    # it (the legacy-tyre MuJoCo car circled at 0.55 rad/s and beta +0.025 rad to the end
    # of the run). 0 = the paper's test alone.
    deactivation_grip_sideslip_rad: float = 0.05
    handover_time_s: float = 1.0
    # Not in the paper (its beta_ref steps): beta_ref moves from the measured beta at
    # activation to kappa_beta delta_d at 1 rad/s, a reference governor that keeps the
    # request reachable while the rear wheels spin up. Measured (docs/design-choices.md): no
    # pass/fail change on any plant; over 100 simulated drivers the worst peak |beta| is
    # 0.47 rad with it, 0.57 rad with the step. 0 = the paper's step.
    sideslip_ref_rate_radps: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self)
        require(0.0 <= self.activation_lambda <= 1.0, self, "activation_lambda",
                "must be in [0, 1]")
        require(0.0 < self.full_throttle_pct <= 100.0, self, "full_throttle_pct",
                "must be in (0, 100]")
        require_range(self, "sideslip_gain", -1.0, 1.0, unit="rad/rad",
                      why="beta_ref = gain x steering-wheel angle must stay a drift")
        require_range(self, "deactivation_dwell_s", 0.0, 60.0, low_open=True, unit="s")
        require_range(self, "deactivation_steer_tol_rad", 0.0, 3 * math.pi, low_open=True,
                      unit="rad")
        require_range(self, "deactivation_throttle_tol_pct", 0.0, 100.0, low_open=True,
                      unit="%")
        require_range(self, "deactivation_sideslip_tol_rad", 0.0, math.pi / 2, low_open=True,
                      unit="rad")
        require_range(self, "deactivation_filter_time_s", 0.0, 60.0, unit="s")
        require_range(self, "deactivation_grip_sideslip_rad", 0.0, math.pi / 2, unit="rad")
        require_range(self, "handover_time_s", 0.0, 60.0, unit="s")
        require_range(self, "sideslip_ref_rate_radps", 0.0, 100.0, unit="rad/s")


def _lateral_accel_capacity(vehicle: VehicleParams, rear_force_n):
    """a_y,ss,max of Sec. III-A for a rear longitudinal force (floats or CasADi)."""
    vp = vehicle
    mu_fzr = vp.friction_coefficient * vp.static_rear_axle_load_n
    fx = saturate_longitudinal_force(rear_force_n, mu_fzr)
    rear = vp.wheelbase_m / (vp.cog_to_front_axle_m * vp.mass_kg) * \
        friction_circle_lateral_capacity(fx, mu_fzr)
    return ca.fmin(vp.friction_coefficient * vp.gravity_mps2, rear)


def _yaw_rate_capacity(vehicle: VehicleParams, speed_mps, sideslip_rad, rear_force_n):
    """r_ss,max = a_y,ss,max / (V cos beta) (floats or CasADi)."""
    return _lateral_accel_capacity(vehicle, rear_force_n) / ca.fmax(
        speed_mps * ca.cos(sideslip_rad), 1e-3)


def max_steady_lateral_accel(vehicle: VehicleParams, rear_force_n: float) -> float:
    """a_y,ss,max of Sec. III-A for a rear longitudinal force."""
    return float(_lateral_accel_capacity(vehicle, rear_force_n))


def max_steady_yaw_rate(vehicle: VehicleParams, speed_mps: float, sideslip_rad: float,
                        rear_force_n: float) -> float:
    """r_ss,max = a_y,ss,max / (V cos beta)."""
    return float(_yaw_rate_capacity(vehicle, speed_mps, sideslip_rad, rear_force_n))


def activation_threshold_function(vehicle: VehicleParams, activation_lambda: float):
    """(V, beta, driver throttle) -> lambda r_ss,max with F_xr from the pedal through the
    motor map, as one CasADi Function: called every sample, it costs ~10 us instead of
    the ~100 us of the same expressions evaluated on floats."""
    v, beta, throttle = (ca.SX.sym(n) for n in ("V", "beta", "throttle"))
    fxr = vehicle.motor.rear_force_n(throttle, v)
    return ca.Function("activation_threshold", [v, beta, throttle],
                       [activation_lambda * _yaw_rate_capacity(vehicle, v, beta, fxr)])


@dataclasses.dataclass(frozen=True)
class Decision:
    mode: Mode
    just_activated: bool
    just_deactivated: bool
    speed_ref_mps: float
    sideslip_ref_rad: float
    driver_weight: float  # share of the driver in the applied commands (1 = driver only)
    activation_yaw_rate_radps: float  # lambda * r_ss,max at this sample


class Supervisor:
    """State machine deciding who drives; call update() once per controller sample."""

    def __init__(self, settings: SupervisorSettings | None = None,
                 vehicle: VehicleParams | None = None):
        self.settings = settings or SupervisorSettings()
        self.vehicle = vehicle or VehicleParams()
        self.mode = Mode.DRIVER
        self.speed_ref_mps = math.nan
        self._calm_since: float | None = None
        self._handover_start = math.nan
        self._beta_filtered = 0.0
        self._last_time: float | None = None
        self._sideslip_ref = math.nan
        # evaluated on buffers: the same Function, ~1 us a sample instead of ~55 us
        self._threshold = ScalarFunction(activation_threshold_function(
            self.vehicle, self.settings.activation_lambda))

    def activation_threshold(self, speed_mps, sideslip_rad, driver_throttle_pct) -> float:
        return self._threshold(speed_mps, sideslip_rad, driver_throttle_pct)

    def abort(self) -> None:
        """The controller cannot act (state outside its model): the driver drives again."""
        self.mode = Mode.DRIVER
        self.speed_ref_mps = math.nan
        self._sideslip_ref = math.nan
        self._calm_since = None

    def _not_drifting(self, yaw_rate_radps: float) -> bool:
        b, s = self._beta_filtered, self.settings
        return abs(b) <= s.deactivation_sideslip_tol_rad or (
            b * yaw_rate_radps > 0 and abs(b) <= s.deactivation_grip_sideslip_rad)

    def update(self, time_s: float, speed_mps: float, sideslip_rad: float,
               yaw_rate_radps: float, driver_steer_rad: float,
               driver_throttle_pct: float) -> Decision:
        s = self.settings
        threshold = self.activation_threshold(speed_mps, sideslip_rad, driver_throttle_pct)
        dt = 0.0 if self._last_time is None else max(time_s - self._last_time, 0.0)
        self._last_time = time_s
        tf = s.deactivation_filter_time_s
        alpha = 1.0 if tf == 0 else min(1.0, dt / tf) if dt > 0 else 0.0
        if self.mode is Mode.DRIVER:
            self._beta_filtered = sideslip_rad  # starts from the state at activation
        else:
            self._beta_filtered += alpha * (sideslip_rad - self._beta_filtered)
        just_on = just_off = False
        if self.mode is Mode.DRIVER:
            if (driver_throttle_pct >= s.full_throttle_pct
                    and abs(yaw_rate_radps) > threshold):
                self.mode = Mode.ACTIVE
                self.speed_ref_mps = speed_mps
                self._sideslip_ref = sideslip_rad
                self._calm_since = None
                just_on = True
        elif self.mode is Mode.ACTIVE:
            calm = (abs(driver_steer_rad) <= s.deactivation_steer_tol_rad
                    and driver_throttle_pct <= s.deactivation_throttle_tol_pct
                    and self._not_drifting(yaw_rate_radps))
            if not calm:
                self._calm_since = None
            elif self._calm_since is None:
                self._calm_since = time_s
            if calm and time_s - self._calm_since >= s.deactivation_dwell_s - 1e-9:
                self.mode = Mode.HANDOVER
                self._handover_start = time_s
                just_off = True
        if self.mode is Mode.HANDOVER:
            elapsed = time_s - self._handover_start
            if s.handover_time_s == 0 or elapsed >= s.handover_time_s - 1e-9:
                self.mode = Mode.DRIVER
                self.speed_ref_mps = math.nan
        if self.mode is Mode.DRIVER:  # (not a dict by mode: the enum's hash costs ~2 us)
            weight = 1.0
        elif self.mode is Mode.ACTIVE:
            weight = 0.0
        else:
            weight = min(1.0, (time_s - self._handover_start) / s.handover_time_s)
        controlling = self.mode is not Mode.DRIVER
        sideslip_ref = math.nan
        if controlling:
            target = s.sideslip_gain * driver_steer_rad
            step = s.sideslip_ref_rate_radps * dt
            if s.sideslip_ref_rate_radps == 0 or not math.isfinite(self._sideslip_ref):
                self._sideslip_ref = target
            elif not just_on:
                self._sideslip_ref += min(max(target - self._sideslip_ref, -step), step)
            sideslip_ref = self._sideslip_ref
        return Decision(
            mode=self.mode, just_activated=just_on, just_deactivated=just_off,
            speed_ref_mps=self.speed_ref_mps if controlling else math.nan,
            sideslip_ref_rad=sideslip_ref,
            driver_weight=weight, activation_yaw_rate_radps=threshold,
        )


def blend(driver: float, controller: float, driver_weight: float) -> float:
    """By-wire mapping: what reaches the actuator (Sec. III-B, delta_w / tau selection)."""
    return driver_weight * driver + (1.0 - driver_weight) * controller
