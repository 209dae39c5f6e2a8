"""Scripted open-loop manoeuvres (no controller), measured through the Plant API only."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from controller.errors import StateError
from drift_testbed.plants.api import PlanarState, Plant

Progress = Callable[[str], None]
#: called with the plant after each 10 ms sample of a manoeuvre (what a plant-specific
#: study records beyond the manoeuvre's result, e.g. an AxleTrace)
Observer = Callable[[Plant], None]
KMH_100_MPS = 100.0 / 3.6
SAMPLE_STEPS = 10  # commands change every 10 plant steps (the controller's 100 Hz)
# Plants that are singular at standstill (the single-track model needs V >= 1 m/s)
# start the launch here; the time from rest to this speed is extrapolated.
LAUNCH_FALLBACK_START_MPS = 1.0


def quiet(_: str) -> None:
    pass


class SpeedHold:
    """PI throttle on speed error: holds a speed on any plant (drag, tyre drag in a turn)
    without knowing its motor map. 40 %/(m/s) and 20 %/(m/s s): a 0.1 m/s error gives
    ~440 N at the rear axle of the Table I car, settling in about 1 s."""

    def __init__(self, speed_mps: float, kp: float = 40.0, ki: float = 20.0) -> None:
        self.speed, self.kp, self.ki = speed_mps, kp, ki
        self.integral = 0.0

    def __call__(self, plant: Plant, dt: float) -> float:
        err = self.speed - plant.speed_mps()
        u = self.kp * err + self.integral
        if -100.0 < u < 100.0:  # no wind-up against the throttle limits
            self.integral += self.ki * err * dt
        return float(np.clip(u, -100.0, 100.0))


def sample_time(plant: Plant) -> float:
    return SAMPLE_STEPS * plant.timestep_s


def _ignore(_: Plant) -> None:
    pass


class AxleTrace:
    """An axle's wheel data at every call (an Observer): mean slip ratio and slip angle
    of its wheels, summed forces and load; samples after until_s are not kept."""

    def __init__(self, axle: str = "rear", until_s: float = math.inf) -> None:
        self.axle, self.until_s = axle, until_s
        self.time_s: list[float] = []
        self.slip_ratio: list[float] = []
        self.slip_angle_rad: list[float] = []
        self.longitudinal_force_n: list[float] = []
        self.lateral_force_n: list[float] = []
        self.normal_load_n: list[float] = []

    def __call__(self, plant: Plant) -> None:
        if plant.time_s > self.until_s + 1e-9:
            return
        w = plant.wheel_data()
        sel = np.array(w.axles) == self.axle
        self.time_s.append(plant.time_s)
        self.slip_ratio.append(float(w.slip_ratio[sel].mean()))
        self.slip_angle_rad.append(float(w.slip_angle_rad[sel].mean()))
        self.longitudinal_force_n.append(float(w.longitudinal_force_n[sel].sum()))
        self.lateral_force_n.append(float(w.lateral_force_n[sel].sum()))
        self.normal_load_n.append(float(w.normal_load_n[sel].sum()))


# --- launch --------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class LaunchResult:
    zero_to_100_kmh_s: float  # nan if 100 km/h was not reached
    start_speed_mps: float  # 0, or LAUNCH_FALLBACK_START_MPS for plants singular at rest
    top_speed_mps: float  # max speed within the run
    lateral_drift_m: float  # |y| of the CoG when 100 km/h is reached (or at the end)
    heading_change_rad: float
    duration_s: float
    max_abs_yaw_rate_radps: float  # over the run


def launch(plant: Plant, duration_s: float = 15.0, stop_at_100: bool = True,
           throttle_pct: float = 100.0, ramp_pctps: float | None = None,
           observe: Observer = _ignore, progress: Progress = quiet) -> LaunchResult:
    """A throttle step to throttle_pct (or a pedal ramp at ramp_pctps up to it), steering
    straight; the car must neither crab nor yaw. observe(plant) after every sample."""
    def pedal(k: int) -> float:
        return throttle_pct if ramp_pctps is None else min(
            throttle_pct, ramp_pctps * k * sample_time(plant))

    start = 0.0
    try:
        plant.reset(PlanarState(speed_mps=0.0))
        plant.apply(0.0, pedal(0))
        plant.step(SAMPLE_STEPS)
    except StateError:
        start = LAUNCH_FALLBACK_START_MPS
        plant.reset(PlanarState(speed_mps=start))
        plant.apply(0.0, pedal(0))
        plant.step(SAMPLE_STEPS)
    t100, drift, heading, top, yaw = math.nan, math.nan, 0.0, 0.0, 0.0
    offset = 0.0
    v_early = None
    for k in range(int(round(duration_s / sample_time(plant)))):
        if k:
            if ramp_pctps is not None:
                plant.apply(0.0, pedal(k))
            plant.step(SAMPLE_STEPS)
        observe(plant)
        v = plant.speed_mps()
        top = max(top, v)
        yaw = max(yaw, abs(plant.yaw_rate_radps()))
        if v_early is None and plant.time_s >= 0.2 - 1e-9:
            v_early = v
            # rest -> start speed at the acceleration of the first 0.2 s
            offset = start * 0.2 / (v - start) if start and v > start else 0.0
        if math.isnan(t100) and v >= KMH_100_MPS:
            t100 = plant.time_s + offset
            drift = abs(float(plant.position_m()[1]))
            heading = abs(plant.heading_rad())
            if stop_at_100:
                break
        if k % 500 == 0:
            progress(f"launch t={plant.time_s:5.1f} s V={v:5.1f} m/s")
    if math.isnan(drift):
        drift = abs(float(plant.position_m()[1]))
        heading = abs(plant.heading_rad())
    return LaunchResult(t100, start, top, drift, heading, plant.time_s, yaw)


# --- steady-state cornering ----------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class CorneringResult:
    speed_mps: float
    max_lateral_accel_mps2: float  # 0.2 s average of V (r + dbeta/dt), largest before a spin
    steer_at_max_rad: float


def max_lateral_accel(plant: Plant, speed_mps: float = 20.0, steer_rate_radps: float = 0.01,
                      max_steer_rad: float = 0.12, progress: Progress = quiet
                      ) -> CorneringResult:
    """Ramp steer at constant speed until the car runs wide or spins (ISO 4138 style)."""
    plant.reset(PlanarState(speed_mps=speed_mps))
    hold, dt = SpeedHold(speed_mps), sample_time(plant)
    window: list[float] = []
    best, steer_best = 0.0, 0.0
    beta = plant.sideslip_rad()
    for k in range(int(round(max_steer_rad / steer_rate_radps / dt))):
        delta = steer_rate_radps * plant.time_s
        plant.apply(delta, hold(plant, dt))
        plant.step(SAMPLE_STEPS)
        # a_y = V (r + dbeta/dt): V r alone overstates it while the car starts to spin
        beta_dot, beta = (plant.sideslip_rad() - beta) / dt, plant.sideslip_rad()
        window.append(plant.speed_mps() * (plant.yaw_rate_radps() + beta_dot))
        if len(window) > 20:
            window.pop(0)
        avg = float(np.mean(window))
        if avg > best:
            best, steer_best = avg, delta
        if abs(plant.sideslip_rad()) > 0.3:
            break  # spun: the limit is behind us
        if k % 200 == 0:
            progress(f"cornering t={plant.time_s:5.1f} s delta={delta:.3f} rad a_y={avg:5.2f}")
    return CorneringResult(speed_mps, best, steer_best)


# --- power oversteer -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class OversteerResult:
    lateral_accel_before_mps2: float
    sideslip_before_rad: float
    max_abs_sideslip_rad: float
    spun: bool  # |beta| exceeded spin_threshold_rad
    time_to_spin_s: float  # after the throttle step; nan if it did not spin
    #: largest sqrt(F_x^2 + F_y^2) / (mu F_z) of any wheel after the step (wheel_data plants)
    max_force_over_mu_fz: float


def power_oversteer(plant: Plant, speed_mps: float = 15.0, steer_rad: float = 0.09,
                    throttle_pct: float = 100.0, settle_s: float = 3.0, hold_s: float = 3.0,
                    spin_threshold_rad: float = 0.5, mu: float = 1.0,
                    observe: Observer = _ignore) -> OversteerResult:
    """Steady left turn near the limit, then the throttle step with the wheel held.

    With wheel data, each plant step after the throttle step also checks the friction
    circle (combined slip): the largest |F| / (mu F_z) of any loaded wheel.
    observe(plant) after every sample from the throttle step on.
    """
    plant.reset(PlanarState(speed_mps=speed_mps))
    hold, dt = SpeedHold(speed_mps), sample_time(plant)
    for _ in range(int(round(settle_s / dt))):
        plant.apply(steer_rad, hold(plant, dt))
        plant.step(SAMPLE_STEPS)
    ay = plant.speed_mps() * plant.yaw_rate_radps()
    beta0 = plant.sideslip_rad()
    t0 = plant.time_s
    beta_max, t_spin, ratio = 0.0, math.nan, math.nan
    wheels = plant.capabilities.wheel_data
    plant.apply(steer_rad, throttle_pct)
    for _ in range(int(round(hold_s / dt))):
        for _ in range(SAMPLE_STEPS if wheels else 1):
            plant.step(1 if wheels else SAMPLE_STEPS)
            if wheels:
                w = plant.wheel_data()
                loaded = w.normal_load_n > 100.0
                if loaded.any():
                    r = np.hypot(w.longitudinal_force_n, w.lateral_force_n)[loaded] / (
                        mu * w.normal_load_n[loaded])
                    ratio = float(np.nanmax([ratio, r.max()]))
        observe(plant)
        beta_max = max(beta_max, abs(plant.sideslip_rad()))
        if math.isnan(t_spin) and beta_max > spin_threshold_rad:
            t_spin = plant.time_s - t0
        if beta_max > 2.0 * spin_threshold_rad:
            break  # spun; the single-track model is singular at |beta| = pi/2
    return OversteerResult(ay, beta0, beta_max, beta_max > spin_threshold_rad, t_spin, ratio)
