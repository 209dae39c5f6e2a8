"""What the double-track plant's characterisation adds to the manoeuvres every plant has
(drift_testbed.characterise.manoeuvres and .tyres, which it uses for the ramp steers,
the launch and power oversteer):

- tyre_curve(): the pure-slip Magic Formula at the static loads (the design values);
- traction_sweep(): rear axle F_x against slip ratio from a throttle ramp, rolling;
- launch() and power_oversteer(): the generic manoeuvres with the rear axle's slip and
  forces recorded (RearAxle), as benchmarks/characterise_double_track.py prints them.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from drift_testbed.characterise import manoeuvres
from drift_testbed.characterise.manoeuvres import SAMPLE_STEPS, AxleTrace, sample_time
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.double_track import model
from drift_testbed.plants.double_track.plant import DoubleTrackPlant

WHEEL_SPIN_SLIP_RATIO = 0.2  # rear mean slip ratio above which the wheels have spun up
LAUNCH_TRACE_S = 3.0  # the launch's rear-axle samples: the first 3 s (the traction phase)


# --- the tyre law itself -----------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class TyreCurve:
    axle: str
    load_n: float  # axle load (two wheels at half of it each)
    cornering_stiffness_npr: float  # axle, slope at zero slip
    lateral_peak_n: float
    lateral_peak_slip_rad: float
    lateral_at_half_rad_share: float  # F_y(0.5 rad) / peak
    slip_stiffness_n: float  # axle, dF_x / dkappa at zero slip
    longitudinal_peak_n: float
    longitudinal_peak_slip_ratio: float  # driving


def _pure_slip_function(k: model.CarConstants) -> ca.Function:
    kappa, tana, fz = ca.SX.sym("kappa", 4), ca.SX.sym("tana", 4), ca.SX.sym("fz", 4)
    fx, fy, mu = model.tyre_forces(kappa, tana, fz, k)
    return ca.Function("pure_slip", [kappa, tana, fz], [fx, fy, mu])


def _static_loads(plant: DoubleTrackPlant) -> np.ndarray:
    front, rear = plant.car.static_wheel_loads_n
    return np.array([front, front, rear, rear])


def _axle_force(plant: DoubleTrackPlant, axle: str, kappa, tana, which: int) -> np.ndarray:
    f = _pure_slip_function(plant.car)
    fz = _static_loads(plant)
    i = 0 if axle == "front" else 2
    return np.array([2 * float(np.asarray(f(np.full(4, q), np.full(4, t), fz)[which])
                               .ravel()[i]) for q, t in zip(kappa, tana, strict=True)])


def pure_lateral_force(plant: DoubleTrackPlant, axle: str, alpha) -> np.ndarray:
    """Axle F_y at the static load against slip angle (no longitudinal slip)."""
    alpha = np.asarray(alpha, dtype=float)
    return _axle_force(plant, axle, np.zeros_like(alpha), np.tan(alpha), 1)


def pure_longitudinal_force(plant: DoubleTrackPlant, axle: str, kappa) -> np.ndarray:
    """Axle F_x at the static load against slip ratio (no slip angle)."""
    kappa = np.asarray(kappa, dtype=float)
    return _axle_force(plant, axle, kappa, np.zeros_like(kappa), 0)


def tyre_curve(plant: DoubleTrackPlant) -> dict[str, TyreCurve]:
    """Pure lateral / longitudinal slip of each axle at its static load (both wheels)."""
    fz = _static_loads(plant)
    alpha = np.linspace(0.0, 1.2, 12001)
    kappa = np.linspace(0.0, 1.0, 10001)
    h = 1e-6
    out = {}
    for axle, i in (("front", 0), ("rear", 2)):
        ay = pure_lateral_force(plant, axle, alpha)
        ax = pure_longitudinal_force(plant, axle, kappa)
        py, px = int(np.argmax(ay)), int(np.argmax(ax))
        stiff_y = float(pure_lateral_force(plant, axle, [math.atan(h)])[0]) / h
        stiff_x = float(pure_longitudinal_force(plant, axle, [h])[0]) / h
        half = float(pure_lateral_force(plant, axle, [0.5])[0])
        out[axle] = TyreCurve(axle, 2 * fz[i], stiff_y, float(ay[py]), float(alpha[py]),
                              half / float(ay[py]), stiff_x, float(ax[px]), float(kappa[px]))
    return out


@dataclasses.dataclass(frozen=True)
class TractionSweep:
    speed_mps: float
    slip_stiffness_n: float  # rear axle F_x / kappa where kappa < 0.03
    peak_force_n: float  # rear axle F_x, largest
    slip_ratio_at_peak: float
    max_slip_ratio: float
    slip_ratio: list[float]  # rear mean kinematic slip ratio every 10 ms
    rear_force_n: list[float]


def traction_sweep(plant: DoubleTrackPlant, speed_mps: float = 10.0,
                   throttle_rate_pctps: float = 100.0, duration_s: float = 2.0
                   ) -> TractionSweep:
    """Rear axle F_x against slip ratio from a throttle ramp on a straight, rolling."""
    plant.reset(PlanarState(speed_mps=speed_mps))
    rear, dt = AxleTrace("rear"), sample_time(plant)
    for i in range(int(round(duration_s / dt))):
        plant.apply(0.0, min(100.0, throttle_rate_pctps * i * dt))
        plant.step(SAMPLE_STEPS)
        rear(plant)
    kap, fx = rear.slip_ratio, rear.longitudinal_force_n
    k, f = np.array(kap), np.array(fx)
    lin = (k > 1e-4) & (k < 0.03)
    stiff = float(np.sum(k[lin] * f[lin]) / np.sum(k[lin] ** 2)) if lin.any() else math.nan
    i = int(np.argmax(f))
    return TractionSweep(speed_mps, stiff, float(f[i]), float(k[i]), float(k.max()), kap, fx)


# --- the generic manoeuvres, with the rear axle recorded ------------------------------------
@dataclasses.dataclass(frozen=True)
class RearAxle:
    max_slip_ratio: float  # rear mean slip ratio, largest
    # from the manoeuvre's step (the launch's start, power oversteer's throttle step) to
    # the rear mean slip ratio first above WHEEL_SPIN_SLIP_RATIO; nan if it never was
    time_to_wheel_spin_s: float
    peak_force_n: float  # rear axle F_x, largest
    slip_ratio_at_peak_force: float
    trace: AxleTrace  # every 10 ms: slip ratio and angle, F_x, F_y, load


def _rear_axle(trace: AxleTrace, step_time_s: float) -> RearAxle:
    kap, fx = np.array(trace.slip_ratio), np.array(trace.longitudinal_force_n)
    spun = np.flatnonzero(kap > WHEEL_SPIN_SLIP_RATIO)
    t_spin = trace.time_s[spun[0]] - step_time_s if spun.size else math.nan
    i = int(np.argmax(fx))
    return RearAxle(float(kap.max()), t_spin, float(fx[i]), float(kap[i]), trace)


def launch(plant: DoubleTrackPlant, duration_s: float = 8.0, throttle_pct: float = 100.0,
           ramp_pctps: float | None = None) -> tuple[manoeuvres.LaunchResult, RearAxle]:
    """manoeuvres.launch over the whole duration (top speed at its end), with the rear
    axle over the first LAUNCH_TRACE_S."""
    trace = AxleTrace("rear", until_s=LAUNCH_TRACE_S)
    result = manoeuvres.launch(plant, duration_s, stop_at_100=False, throttle_pct=throttle_pct,
                               ramp_pctps=ramp_pctps, observe=trace)
    return result, _rear_axle(trace, 0.0)


def power_oversteer(plant: DoubleTrackPlant, **kwargs
                    ) -> tuple[manoeuvres.OversteerResult, RearAxle]:
    """manoeuvres.power_oversteer (same keywords), with the rear axle after the step."""
    trace = AxleTrace("rear")
    result = manoeuvres.power_oversteer(plant, observe=trace, **kwargs)
    return result, _rear_axle(trace, trace.time_s[0] - sample_time(plant))
