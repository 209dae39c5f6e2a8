"""A plant written outside drift-testbed: a planar bicycle with tanh tyres, Euler at 1 kHz.

It only uses the public plug-in interface: drift_testbed.plants (Plant, PlanarState,
PlantSpec, CommonPlantParams) and the project's motor map. Its tyre,
F_y = mu F_z tanh(C alpha / (mu F_z)), has the same cornering stiffness as the
controller's Fiala model but a softer saturation: a small, deliberate model mismatch.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controller.errors import StateError
from controller.validation import require
from drift_testbed.plants import CommonPlantParams, PlanarState, Plant, PlantSpec


@dataclasses.dataclass(frozen=True)
class ToyParams(CommonPlantParams):
    """CommonPlantParams (friction, mass, motor scales used here) plus:

    | field | unit | meaning |
    | --- | --- | --- |
    | timestep_s | s | Euler step |
    """

    timestep_s: float = 0.001

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0 < self.timestep_s <= 0.002, self, "timestep_s", "must be in (0, 0.002]")


class ToyBicycle(Plant):
    label = "toy-bicycle"

    def __init__(self, params: ToyParams, *, vehicle, seed: int = 0):
        p, vp = params, vehicle
        self.params, self.timestep_s = p, p.timestep_s
        self.m = vp.mass_kg * p.mass_scale
        self.iz = vp.yaw_inertia_kgm2 * p.mass_scale * p.yaw_inertia_scale
        self.a = vp.cog_to_front_axle_m - p.cog_shift_m
        self.b = vp.cog_to_rear_axle_m + p.cog_shift_m
        g, length = vp.gravity_mps2, self.a + self.b
        mu = vp.friction_coefficient * p.friction_scale
        self.fmax_f = mu * p.front_friction_scale * self.m * g * self.b / length
        self.fmax_r = mu * p.rear_friction_scale * self.m * g * self.a / length
        self.cf, self.cr = vp.front_cornering_stiffness_npr, vp.rear_cornering_stiffness_npr
        self.motor = vp.motor
        self.torque_scale = p.motor_torque_scale
        self._s = np.zeros(6)  # V, beta, r, x, y, psi
        self._cmd = (0.0, 0.0)
        self._steps = 0

    def reset(self, state: PlanarState) -> None:
        self._s = np.array([state.speed_mps, state.sideslip_rad, state.yaw_rate_radps,
                            state.x_m, state.y_m, state.heading_rad], dtype=float)
        self._cmd = (state.road_wheel_angle_rad, 0.0)
        self._steps = 0

    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        cmd = (float(road_wheel_angle_rad), float(throttle_pct))
        if not all(map(math.isfinite, cmd)):
            raise StateError(f"toy bicycle: non-finite command {cmd}")
        self._cmd = cmd

    def step(self, n: int = 1) -> None:
        dt = self.timestep_s
        delta, thr = self._cmd
        m = self.motor
        for _ in range(n):
            v, beta, r, _x, _y, psi = self._s
            vx, vy = v * math.cos(beta), v * math.sin(beta)
            alpha_f = delta - math.atan2(vy + self.a * r, max(vx, 0.5))
            alpha_r = -math.atan2(vy - self.b * r, max(vx, 0.5))
            fx = self.torque_scale * float(m.rear_force_n(thr, v))
            fx = max(-0.99 * self.fmax_r, min(0.99 * self.fmax_r, fx))
            fyr_max = math.sqrt(self.fmax_r**2 - fx**2)
            fyf = self.fmax_f * math.tanh(self.cf * alpha_f / self.fmax_f)
            fyr = fyr_max * math.tanh(self.cr * alpha_r / fyr_max)
            v_dot = (-fyf * math.sin(delta - beta) + fx * math.cos(beta)
                     + fyr * math.sin(beta)) / self.m
            lat = fyf * math.cos(delta - beta) - fx * math.sin(beta) + fyr * math.cos(beta)
            beta_dot = lat / (self.m * v) - r
            r_dot = (self.a * fyf * math.cos(delta) - self.b * fyr) / self.iz
            self._s += dt * np.array([v_dot, beta_dot, r_dot, v * math.cos(psi + beta),
                                      v * math.sin(psi + beta), r])
            self._steps += 1
            if not (np.isfinite(self._s).all() and self._s[0] > 1.0
                    and abs(self._s[1]) < math.pi / 2):
                raise StateError(f"toy bicycle left its model at t = {self.time_s:.3f} s")

    @property
    def time_s(self) -> float:
        return self._steps * self.timestep_s

    def speed_mps(self) -> float:
        return float(self._s[0])

    def sideslip_rad(self) -> float:
        return float(self._s[1])

    def yaw_rate_radps(self) -> float:
        return float(self._s[2])

    def position_m(self) -> np.ndarray:
        return self._s[3:5].copy()

    def heading_rad(self) -> float:
        return float(self._s[5])

    def road_wheel_angle_rad(self) -> float:
        return self._cmd[0]


SPEC = PlantSpec(name="toy-bicycle", plant_class=ToyBicycle, params_class=ToyParams,
                 perturbations=("friction", "rear_friction", "mass"),
                 description="example plug-in: bicycle model with tanh tyres (tests/plugins)")
