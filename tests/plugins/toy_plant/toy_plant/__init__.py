"""A plant written outside drift-testbed, as an example to copy (docs/plugins.md).

A planar bicycle with tanh tyres, F_y = mu F_z tanh(C alpha / (mu F_z)), integrated with
explicit Euler at 1 kHz. Its tyre has the controller's cornering stiffness but a softer
saturation than the Fiala model: a small, deliberate model mismatch.

It uses only the public plug-in interface, everything from `drift_testbed.plants`:
- `Plant`, `PlanarState`, `PlantCapabilities`, `PlantSpec` (the interface, registration);
- `CommonPlantParams` and the validation helpers (its settings);
- `DelayedNoisySensor` (latency_s and noise_* of measure()), `FrictionStep` (the
  friction step), `finite_command` and `StateError` (bad commands and states).

Its car is its own (`ToyParams`), never the `vehicle` argument: that is the controller's
model, and `--set vehicle.friction_coefficient=0.8` must tell the controller about the
road, not change the road.

What it models is declared once, in SPEC.perturbations and ToyBicycle.capabilities;
drift-testbed derives the [plant] fields it accepts from that. It does not model
cog_shift_m (its CoG is fixed), so a scenario that sets plant.cog_shift_m on it is
refused instead of silently ignored.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from drift_testbed.plants import (
    CommonPlantParams,
    DelayedNoisySensor,
    FrictionStep,
    PlanarState,
    Plant,
    PlantCapabilities,
    PlantSpec,
    StateError,
    finite_command,
    require,
    require_range,
)

GRAVITY_MPS2 = 9.81
# below this the slip angles are taken at this forward speed (the model is singular at 0)
MIN_FORWARD_SPEED_MPS = 0.5


@dataclasses.dataclass(frozen=True)
class ToyParams(CommonPlantParams):
    """CommonPlantParams (the perturbations declared in SPEC) plus the toy's own car.

    | field | unit | meaning |
    | --- | --- | --- |
    | timestep_s | s | Euler step |
    | mass_kg | kg | mass m |
    | yaw_inertia_kgm2 | kg m^2 | yaw inertia I_zz |
    | cog_to_front_axle_m, cog_to_rear_axle_m | m | a, b |
    | front_cornering_stiffness_npr, rear_cornering_stiffness_npr | N/rad | axle C_alpha |
    | friction_coefficient | - | tyre-road mu |
    | drive_force_n | N | largest rear-axle drive force (full throttle, low speed) |
    | drive_power_w | W | drive power limit: force <= power / max(V, 1 m/s) |

    The defaults are the paper's Table I car and a 250 kW motor, so that the controller's
    nominal model is close to this car; they are the toy's numbers all the same.
    """

    timestep_s: float = 0.001
    mass_kg: float = 1937.0
    yaw_inertia_kgm2: float = 1287.0
    cog_to_front_axle_m: float = 1.347
    cog_to_rear_axle_m: float = 1.393
    front_cornering_stiffness_npr: float = 132e3
    rear_cornering_stiffness_npr: float = 158e3
    friction_coefficient: float = 1.0
    drive_force_n: float = 10.9e3  # 400 N m x gear 9 / 0.33 m
    drive_power_w: float = 250e3

    def __post_init__(self) -> None:
        super().__post_init__()  # types, finite numbers, the shared fields' bounds
        require(0 < self.timestep_s <= 0.002, self, "timestep_s",
                "must be in (0, 0.002] s (explicit Euler)")
        require_range(self, "mass_kg", 200.0, 5000.0, unit="kg")
        require_range(self, "yaw_inertia_kgm2", 100.0, 10000.0, unit="kg m^2")
        for name in ("cog_to_front_axle_m", "cog_to_rear_axle_m"):
            require_range(self, name, 0.3, 3.0, unit="m")
        for name in ("front_cornering_stiffness_npr", "rear_cornering_stiffness_npr"):
            require_range(self, name, 1e3, 1e6, unit="N/rad")
        require_range(self, "friction_coefficient", 0.1, 2.0)
        require_range(self, "drive_force_n", 0.0, 1e5, low_open=True, unit="N")
        require_range(self, "drive_power_w", 0.0, 2e6, low_open=True, unit="W")


class ToyBicycle(Plant):
    label = "toy-bicycle"
    # it applies the shared friction step (FrictionStep below); no wheel data, no 3D model
    capabilities = PlantCapabilities(friction_step=True)

    def __init__(self, params: ToyParams, *, vehicle, seed: int = 0):
        # `vehicle` is the controller's model: this plant's car is `params` alone
        p = self.params = params
        self.timestep_s = p.timestep_s
        self.m = p.mass_kg * p.mass_scale
        self.iz = p.yaw_inertia_kgm2 * p.mass_scale * p.yaw_inertia_scale
        self.a, self.b = p.cog_to_front_axle_m, p.cog_to_rear_axle_m
        length = self.a + self.b
        mu = p.friction_coefficient * p.friction_scale
        self.fmax_f0 = mu * p.front_friction_scale * self.m * GRAVITY_MPS2 * self.b / length
        self.fmax_r0 = mu * p.rear_friction_scale * self.m * GRAVITY_MPS2 * self.a / length
        self.cf, self.cr = p.front_cornering_stiffness_npr, p.rear_cornering_stiffness_npr
        self.drive_force_n = p.drive_force_n * p.motor_torque_scale
        self.drive_power_w = p.drive_power_w * p.motor_torque_scale
        self._sensor = DelayedNoisySensor(p, self.timestep_s, seed)
        self._friction_step = FrictionStep(p)
        self._road = 1.0  # mu factor of the friction step
        self._s = np.zeros(6)  # V, beta, r, x, y, psi
        self._cmd = (0.0, 0.0)
        self._steps = 0

    def reset(self, state: PlanarState) -> None:
        self._s = np.array([state.speed_mps, state.sideslip_rad, state.yaw_rate_radps,
                            state.x_m, state.y_m, state.heading_rad], dtype=float)
        self._cmd = (state.road_wheel_angle_rad, 0.0)
        self._steps = 0
        self._road = 1.0
        self._friction_step.reset()
        self._sensor.reset(self._s[:3])

    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        self._cmd = finite_command("toy-bicycle", road_wheel_angle_rad, throttle_pct)

    def step(self, n: int = 1) -> None:
        if self._friction_step.due(self.time_s):
            self._road = self.params.friction_step_scale
        dt = self.timestep_s
        delta, thr = self._cmd
        fmax_f, fmax_r = self.fmax_f0 * self._road, self.fmax_r0 * self._road
        for _ in range(n):
            v, beta, r, _x, _y, psi = self._s
            vx, vy = v * math.cos(beta), v * math.sin(beta)
            alpha_f = delta - math.atan2(vy + self.a * r, max(vx, MIN_FORWARD_SPEED_MPS))
            alpha_r = -math.atan2(vy - self.b * r, max(vx, MIN_FORWARD_SPEED_MPS))
            fx = thr / 100.0 * min(self.drive_force_n, self.drive_power_w / max(v, 1.0))
            fx = max(-0.99 * fmax_r, min(0.99 * fmax_r, fx))  # the rear friction circle
            fyr_max = math.sqrt(fmax_r**2 - fx**2)
            fyf = fmax_f * math.tanh(self.cf * alpha_f / fmax_f)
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
            if self._sensor.delayed:
                self._sensor.record(self._s[:3])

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

    def measure(self) -> np.ndarray:
        return self._sensor.read(self._s[:3])


SPEC = PlantSpec(
    name="toy-bicycle", plant_class=ToyBicycle, params_class=ToyParams,
    # everything CommonPlantParams offers but cog_shift_m
    perturbations=("friction", "front_friction", "rear_friction", "mass", "payload_kg",
                   "yaw_inertia", "motor_torque", "noise_speed_mps", "noise_sideslip_rad",
                   "noise_yaw_rate_radps", "latency_s"),
    description="example plug-in: bicycle model with tanh tyres (tests/plugins)")
