"""DoubleTrackPlant: the model of model.py stepped through compiled CasADi Functions.

The per-step maths is one SX Function (all four wheels and the integrator step);
ten steps are fused into one graph, which is how the closed loop calls the plant
(100 Hz controller, 1 kHz plant). The car's constants are a parameter vector of
those functions (stepping.py), so every car, perturbed or not, uses the same compiled
C library (or, without a C compiler, CasADi's virtual machine on the same functions:
the same numbers), called on preallocated numpy arrays: a 10-step call costs one
Python call.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from controller.compiled import BufferedFunction
from controller.errors import ConfigError, StateError
from controller.vehicle import MotorParams, VehicleParams
from drift_testbed.plants.api import PlanarState, Plant, PlantCapabilities, WheelData
from drift_testbed.plants.common import FrictionStep, after_friction_step, finite_command
from drift_testbed.plants.double_track import model, stepping
from drift_testbed.plants.double_track.params import DoubleTrackPlantParams
from drift_testbed.plants.double_track.stepping import CHUNK
from drift_testbed.plants.sensors import DelayedNoisySensor

# Beyond these the model is outside what it describes (the motor stops producing torque
# at 61 m/s; 100 m/s is the scenario schema's speed bound).
MAX_SPEED_MPS = 100.0
MAX_WHEEL_SURFACE_SPEED_MPS = 150.0
# mu_i below this share of the nominal mu: the linear load sensitivity has left the
# range it was written for (a wheel carrying several times its static load).
MIN_MU_SHARE = 0.2


class DoubleTrackPlant(Plant):
    """Planar double-track car, Magic Formula tyres, wheel spin, relaxation, load transfer.

    The car is Table I (controller.vehicle defaults) with MotorParams, perturbed by
    the params; the scenario's [vehicle] is the controller's model and is not used
    (a mismatch study keeps the two apart, as on the MuJoCo car).
    """

    label = "double-track"
    capabilities = PlantCapabilities(wheel_data=True, friction_step=True)

    def __init__(self, params: DoubleTrackPlantParams | None = None, *,
                 vehicle: VehicleParams | None = None, seed: int = 0,
                 motor: MotorParams | None = None) -> None:
        self.params = DoubleTrackPlantParams() if params is None else params
        if not isinstance(self.params, DoubleTrackPlantParams):
            raise ConfigError(f"DoubleTrackPlant: params must be DoubleTrackPlantParams, "
                              f"got {type(params).__name__}")
        del vehicle  # the plant is its own car (see the class docstring)
        p = self.params
        self.timestep_s = p.timestep_s
        self._x = np.zeros(model.NX)
        self._u = np.zeros(2)
        self._x1 = np.zeros(model.NX)
        self._uk = np.zeros((CHUNK, 2))  # column-major 2 x CHUNK
        self._xk = np.zeros((CHUNK, model.NX))  # column-major NX x CHUNK
        self._w = np.zeros((6, 4))  # column-major 4 x 6
        self._reset_in = np.zeros(4)
        self._reset_out = np.zeros((3, 4))
        self._health = np.zeros(4)
        self._models = [self._model(model.car(p, motor=motor))]
        self._friction_step = FrictionStep(p)
        if not self._friction_step.done:  # built now: the step itself costs nothing
            self._models.append(self._model(model.car(after_friction_step(p), motor=motor)))
        self._use_model(0)
        self.motor = self.car.motor

        self._delay_steps = int(round(p.steering_delay_s / self.timestep_s))
        self._delay: collections.deque = collections.deque()
        self._sensor = DelayedNoisySensor(p, self.timestep_s, seed)
        self._cmd = 0.0
        self._steps = 0
        self.reset(PlanarState(speed_mps=0.0))

    def _model(self, car: model.CarConstants) -> tuple:
        """The functions of one car (its parameter vector), bound to the plant's buffers:
        compiled, or CasADi's virtual machine on the same functions without a compiler."""
        p = np.array(model.parameters(car))
        io = {stepping.STEP: [self._x, self._u, p, self._x1],
              stepping.MANY: [self._x, self._uk, p, self._xk],
              stepping.WHEELS: [self._x, p, self._w],
              stepping.RESET: [self._reset_in, p, self._reset_out],
              stepping.CHECKS: [self._x, p, self._health]}
        lib = stepping.library(self.timestep_s, car.motor)
        if lib is not None:
            bound = [lib.bind(name, [a.reshape(-1) for a in arrays])
                     for name, arrays in io.items()]
        else:
            fns = stepping.functions(self.timestep_s, car.motor)
            bound = [BufferedFunction(fns[name], arrays[:-1], arrays[-1:])
                     for name, arrays in io.items()]
        return (car, *bound)

    def _use_model(self, i: int) -> None:
        (self.car, self._one, self._many, self._wheels, self._reset,
         self._checks) = self._models[i]

    # --- Plant interface ------------------------------------------------------------
    def reset(self, state: PlanarState) -> None:
        self._friction_step.reset()
        self._use_model(0)
        values = [getattr(state, f.name) for f in dataclasses.fields(state)]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise StateError(f"DoubleTrackPlant.reset: non-finite or non-numeric state {state}")
        limit = self.params.steering_limit_rad
        delta = min(max(float(state.road_wheel_angle_rad), -limit), limit)
        vx = state.speed_mps * math.cos(state.sideslip_rad)
        vy = state.speed_mps * math.sin(state.sideslip_rad)
        r = float(state.yaw_rate_radps)
        self._reset_in[:] = (vx, vy, r, delta)
        self._reset()
        omega, kappa, tana = self._reset_out
        x = self._x
        x[:] = 0.0
        x[0:6] = (state.x_m, state.y_m, state.heading_rad, vx, vy, r)
        # wheels rolling at the reset speed, tyres in the steady state of that motion
        x[6:10], x[10:14], x[14:18] = omega, kappa, tana
        x[model.IX["delta_rl"]] = x[model.IX["delta"]] = delta
        # the accelerations of the steady motion (v constant in the body frame)
        x[model.IX["ax_f"]], x[model.IX["ay_f"]] = -r * vy, r * vx
        self._u[:] = (delta, 0.0)
        self._cmd = delta
        self._delay = collections.deque([delta] * self._delay_steps)
        self._steps = 0
        self._check("reset")
        self._sensor.reset(self._truth())

    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        delta, tau = finite_command("DoubleTrackPlant", road_wheel_angle_rad, throttle_pct)
        # actuator ranges (as on the MuJoCo car): the rack's travel, the pedal's 100 %
        limit = self.params.steering_limit_rad
        self._cmd = min(max(delta, -limit), limit)
        self._u[1] = min(max(tau, -100.0), 100.0)

    def step(self, n: int = 1) -> None:
        if self._friction_step.due(self.time_s):
            self._use_model(1)
        delayed = self._sensor.delayed
        while n > 0:
            if n >= CHUNK:
                uk = self._uk
                uk[:, 1] = self._u[1]
                if self._delay_steps:
                    for i in range(CHUNK):
                        self._delay.append(self._cmd)
                        uk[i, 0] = self._delay.popleft()
                else:
                    uk[:, 0] = self._cmd
                self._many()
                if delayed:
                    for row in self._xk:
                        self._sensor.record(self._truth_of(row))
                self._x[:] = self._xk[-1]
                n -= CHUNK
                self._steps += CHUNK
            else:
                if self._delay_steps:
                    self._delay.append(self._cmd)
                    self._u[0] = self._delay.popleft()
                else:
                    self._u[0] = self._cmd
                self._one()
                self._x[:] = self._x1
                n -= 1
                self._steps += 1
                if delayed:
                    self._sensor.record(self._truth())
        self._check("step")

    @property
    def time_s(self) -> float:
        return self._steps * self.timestep_s

    def speed_mps(self) -> float:
        return math.hypot(self._x[3], self._x[4])

    def sideslip_rad(self) -> float:
        return math.atan2(self._x[4], self._x[3])

    def yaw_rate_radps(self) -> float:
        return float(self._x[5])

    def position_m(self) -> np.ndarray:
        return self._x[0:2].copy()

    def heading_rad(self) -> float:
        return float(self._x[2])

    def road_wheel_angle_rad(self) -> float:
        return float(self._x[model.IX["delta"]])

    def measure(self) -> np.ndarray:
        """[V, beta, r] as the controller sees them: latency_s old, plus noise."""
        return self._sensor.read(self._truth())

    def logged_truth(self) -> tuple[float, float, float, float, float, float]:
        """Plant.logged_truth from one read of the state."""
        x = self._x.tolist()
        vx, vy = x[3], x[4]
        return (x[0], x[1], x[2], x[model.IX["delta"]], math.hypot(vx, vy), math.atan2(vy, vx))

    def wheel_data(self) -> WheelData:
        """Per-wheel slips (kinematic, WheelData's definitions), loads and the forces of
        the tyres' transient slips, wheel frames."""
        self._wheels()
        w = self._w
        return WheelData(names=model.WHEELS, axles=model.AXLES,
                         slip_ratio=w[0].copy(), slip_angle_rad=w[1].copy(),
                         normal_load_n=w[2].copy(), longitudinal_force_n=w[3].copy(),
                         lateral_force_n=w[4].copy(), in_contact=w[2] > 0.0)

    # --- extra accessors -------------------------------------------------------------
    def state_vector(self) -> np.ndarray:
        """The full state, in the order of model.STATE_NAMES."""
        return self._x.copy()

    def friction_coefficients(self) -> np.ndarray:
        """mu_i of each wheel at its current load (the tyre's force limit mu_i F_z)."""
        self._wheels()
        return self._w[5].copy()

    def wheel_spin_radps(self) -> np.ndarray:
        return self._x[6:10].copy()

    def motor_speed_radps(self) -> float:
        return float(self.motor.gear_ratio * 0.5 * (self._x[8] + self._x[9]))

    def throttle_pct(self) -> float:
        return float(self._u[1])

    # --- helpers -------------------------------------------------------------------------
    def _truth_of(self, x: np.ndarray) -> np.ndarray:
        return np.array([math.hypot(x[3], x[4]), math.atan2(x[4], x[3]), x[5]])

    def _truth(self) -> np.ndarray:
        return self._truth_of(self._x)

    def _check(self, where: str) -> None:
        """StateError if the state is non-finite or outside the model's validity (one
        compiled evaluation; the message is built only on failure)."""
        self._checks()
        total, speed, spin, mu_share = self._health
        if (math.isfinite(total) and speed <= MAX_SPEED_MPS
                and spin <= MAX_WHEEL_SURFACE_SPEED_MPS and mu_share >= MIN_MU_SHARE):
            return
        x, t = self._x, self.time_s
        if not np.isfinite(x).all():
            bad = [model.STATE_NAMES[i] for i in np.flatnonzero(~np.isfinite(x))]
            raise StateError(f"double-track plant: non-finite state ({', '.join(bad)}) "
                             f"during {where} at t = {t:.3f} s")
        if speed > MAX_SPEED_MPS:
            raise StateError(f"double-track plant: speed {speed:.1f} m/s above "
                             f"{MAX_SPEED_MPS:g} m/s at t = {t:.3f} s")
        if spin > MAX_WHEEL_SURFACE_SPEED_MPS:
            raise StateError(f"double-track plant: wheel surface speed {spin:.1f} m/s above "
                             f"{MAX_WHEEL_SURFACE_SPEED_MPS:g} m/s at t = {t:.3f} s")
        raise StateError(f"double-track plant: a wheel load left the load-sensitivity "
                         f"model's range (mu_i = {mu_share:.2f} x mu) at t = {t:.3f} s")
