"""A controller written outside drift-testbed, as an example to copy (docs/plugins.md).

`toy-lqr`: a small non-NMPC baseline. The paper's supervisor (controller.supervisor)
decides when the controller has authority and what it tracks (V_ref frozen at
activation, beta_ref = kappa_beta x the driver's wheel); while it has authority, a
linear state feedback around the drift equilibrium of that reference holds the car:

    x = [V, beta, r],  u = [road-wheel angle delta, rear-axle force F_xr]
    (x_eq, u_eq) = controller.equilibrium: the drift equilibrium at (V_ref, beta_ref)
    u = u_eq - K (x - x_eq),  K = discrete LQR gain of the single-track model
        (controller.model) linearised at (x_eq, u_eq), zero-order hold over a sample

F_xr becomes throttle through the controller's motor map; the handover blends back to
the driver as the assisted controller does. The equilibrium follows the reference; the
gain is re-computed when the reference has moved by 5 mrad or 5 cm/s.

It is a baseline, not a recommendation: a linear law around one point at a time, no
constraints, no friction adaptation; `drift-testbed score` measures how it compares
with the NMPC.

It uses only public interfaces: drift_testbed.controllers (Controller, ControlOutput,
ControllerSpec), drift_testbed.events (Event), and the controller package's model,
equilibrium solver and supervisor.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import scipy.linalg

from controller.equilibrium import EquilibriumSolver, in_domain
from controller.model import planar_dynamics
from controller.supervisor import Mode, Supervisor, blend
from drift_testbed.controllers import MODE_CODES, Controller, ControllerSpec, ControlOutput
from drift_testbed.events import Event, EventKind, Level

# the `mode` column's codes, as docs/outputs.md defines them (the
# metrics read activation and handover from it)
# the steering wheel's lock (paper Sec. IV: 3 pi rad)
STEER_WHEEL_LOCK_RAD = 3 * math.pi


@dataclasses.dataclass(frozen=True)
class LqrWeights:
    """Bryson's rule: each weight is 1 / (the deviation accepted)^2.

    | field | unit | meaning |
    | --- | --- | --- |
    | speed_mps, sideslip_rad, yaw_rate_radps | m/s, rad, rad/s | accepted state errors |
    | road_wheel_rad, rear_force_n | rad, N | accepted input moves |
    """

    speed_mps: float = 1.0
    sideslip_rad: float = 0.02
    yaw_rate_radps: float = 0.05
    road_wheel_rad: float = 0.05
    rear_force_n: float = 1500.0

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        q = np.diag(1.0 / np.array([self.speed_mps, self.sideslip_rad,
                                    self.yaw_rate_radps]) ** 2)
        r = np.diag(1.0 / np.array([self.road_wheel_rad, self.rear_force_n]) ** 2)
        return q, r


def _linearisation(vehicle) -> ca.Function:
    """(x, u) -> (A, B) of dx/dt = f(x, u), the single-track model."""
    x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 2)
    f = planar_dynamics(x[0], x[1], x[2], u[0], u[1], vehicle)
    return ca.Function("toy_lqr_linearisation", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])


def lqr_gain(a: np.ndarray, b: np.ndarray, sample_time_s: float,
             weights: LqrWeights) -> np.ndarray:
    """The discrete LQR gain K (u = -K x) of the continuous (A, B) held over a sample."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    phi = scipy.linalg.expm(block * sample_time_s)
    ad, bd = phi[:n, :n], phi[:n, n:]
    q, r = weights.matrices()
    p = scipy.linalg.solve_discrete_are(ad, bd, q, r)
    return np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)


class ToyLqrController(Controller):
    log_columns = ("mode", "yaw_rate_eq_radps", "lqr_has_equilibrium")

    def __init__(self, vehicle, supervisor_settings, sample_time_s: float,
                 weights: LqrWeights | None = None):
        self.vehicle = vehicle
        self.sample_time_s = sample_time_s
        self.weights = weights or LqrWeights()
        self.supervisor = Supervisor(supervisor_settings, vehicle)
        self._solver = EquilibriumSolver(vehicle)
        self._linearise = _linearisation(vehicle)
        self._key: tuple[float, float] | None = None
        self._eq = None
        self._gain: np.ndarray | None = None

    def _operating_point(self, speed_ref: float, sideslip_ref: float):
        """(equilibrium, gain) of the reference: the equilibrium follows every move of the
        reference (one Newton step from the last, so the commands stay continuous), the
        gain is re-computed when the reference moved by 5 mrad or 5 cm/s since the last
        one. Where the reference has no equilibrium the last point is kept (None, None
        before any)."""
        key = (speed_ref, sideslip_ref)
        if self._eq is not None and key == (self._eq.speed_mps, self._eq.sideslip_rad):
            return self._eq, self._gain
        if not in_domain(speed_ref, sideslip_ref):
            return self._eq, self._gain
        eq = self._solver.track(speed_ref, sideslip_ref, self._eq)
        if eq is None:
            return self._eq, self._gain
        moved = self._key is None or abs(key[0] - self._key[0]) > 5e-2 or abs(
            key[1] - self._key[1]) > 5e-3
        if moved:
            x_eq = [eq.speed_mps, eq.sideslip_rad, eq.yaw_rate_radps]
            u_eq = [eq.road_wheel_angle_rad, eq.rear_force_n]
            a, b = (np.array(m) for m in self._linearise(x_eq, u_eq))
            try:
                self._gain, self._key = lqr_gain(a, b, self.sample_time_s, self.weights), key
            except (np.linalg.LinAlgError, ValueError):
                pass  # not stabilisable here: keep the last gain
        if self._gain is None:
            return None, None
        self._eq = eq
        return self._eq, self._gain

    def step(self, time_s, measurement, driver) -> ControlOutput:
        if driver is None:
            reason = "toy-lqr needs a driver (a drift scenario)"
            return ControlOutput(0.0, 0.0, 0.0, 0.0, abort=reason, events=[
                Event(time_s, EventKind.CONTROLLER_ABORTED, Level.WARN, reason)])
        v, beta, r = (float(x) for x in measurement)
        dec = self.supervisor.update(time_s, v, beta, r, driver.steer_wheel_rad,
                                     driver.throttle_pct)
        events = []
        if dec.just_activated:
            events.append(Event(time_s, EventKind.ACTIVATED, Level.INFO,
                                f"activated: V_ref = {dec.speed_ref_mps:.2f} m/s"))
        if dec.just_deactivated:
            events.append(Event(time_s, EventKind.DEACTIVATED, Level.INFO,
                                "deactivation condition held: handing back to the driver"))
        out = ControlOutput(
            steer_wheel_rad=driver.steer_wheel_rad, throttle_pct=driver.throttle_pct,
            road_wheel_angle_cmd_rad=self.vehicle.steering_ratio * driver.held_steer_wheel_rad,
            throttle_cmd_pct=driver.held_throttle_pct, mode=dec.mode.value,
            active=dec.mode is not Mode.DRIVER, events=events,
            log={"mode": MODE_CODES[dec.mode], "yaw_rate_eq_radps": math.nan,
                 "lqr_has_equilibrium": 0.0})
        if not out.active:
            return out
        out.speed_ref_mps, out.sideslip_ref_rad = dec.speed_ref_mps, dec.sideslip_ref_rad
        eq, gain = self._operating_point(dec.speed_ref_mps, dec.sideslip_ref_rad)
        if eq is None:
            return out  # no drift equilibrium yet: the driver's inputs go through
        x_err = np.array([v - eq.speed_mps, beta - eq.sideslip_rad, r - eq.yaw_rate_radps])
        delta, force = np.array([eq.road_wheel_angle_rad, eq.rear_force_n]) - gain @ x_err
        steer = float(np.clip(delta / self.vehicle.steering_ratio, -STEER_WHEEL_LOCK_RAD,
                              STEER_WHEEL_LOCK_RAD))
        throttle = float(np.clip(self.vehicle.motor.throttle_for_force(float(force), v),
                                 0.0, 100.0))
        w = dec.driver_weight
        out.steer_wheel_rad = blend(driver.steer_wheel_rad, steer, w)
        out.throttle_pct = blend(driver.throttle_pct, throttle, w)
        out.road_wheel_angle_cmd_rad = self.vehicle.steering_ratio * blend(
            driver.held_steer_wheel_rad, steer, w)
        out.throttle_cmd_pct = blend(driver.held_throttle_pct, throttle, w)
        out.log.update(yaw_rate_eq_radps=eq.yaw_rate_radps, lqr_has_equilibrium=1.0)
        return out


SPEC = ControllerSpec(
    name="toy-lqr",
    build=lambda sc: ToyLqrController(sc.vehicle, sc.supervisor, sc.nmpc.sample_time_s),
    description="example plug-in: the paper's supervisor + LQR state feedback around the "
                "drift equilibrium (tests/plugins)",
)
