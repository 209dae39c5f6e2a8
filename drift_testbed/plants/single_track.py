"""The nominal plant: the controller's own single-track model integrated at 1 kHz.

Used for the paper's Sec. IV-A experiment (perfect model knowledge) and to
separate parameter mismatch from model mismatch in robustness studies. The
dynamics come from controller.model (one source of truth); the pose (x, y,
heading) is integrated alongside so trajectories can be drawn.

Plant-side perturbations (the CommonPlantParams fields: friction, mass, yaw
inertia, CoG position, motor torque, sensor noise and latency) change only the
VehicleParams this plant integrates (plant_vehicle()); the controller keeps
the scenario's [vehicle], so a sweep on this plant measures pure parameter
mismatch, and the same sweep on the MuJoCo plant adds the model mismatch.
With every field at its default the plant is the nominal model, bit for bit.
Registered as plant `single-track` (SPEC below).
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from controller.compiled import BufferedFunction
from controller.errors import StateError
from controller.model import (
    MIN_SPEED_MPS,
    planar_dynamics,
    rear_axle_load_n,
    rk4_step,
    tyre_forces,
)
from controller.validation import require
from controller.vehicle import VehicleParams
from drift_testbed.plants.api import PlanarState, Plant, PlantCapabilities, WheelData
from drift_testbed.plants.common import (
    CommonPlantParams,
    FrictionStep,
    after_friction_step,
    finite_command,
)
from drift_testbed.plants.perturbations import COMMON
from drift_testbed.plants.registry import PlantSpec
from drift_testbed.plants.sensors import DelayedNoisySensor


@dataclasses.dataclass(frozen=True)
class SingleTrackPlantParams(CommonPlantParams):
    """CommonPlantParams plus:

    | field | unit | meaning |
    | --- | --- | --- |
    | timestep_s | s | integration step (paper: 1 kHz) |

    mass_scale multiplies m and I_zz, cog_shift_m moves the CoG (a -= shift,
    b += shift). The cornering stiffnesses stay at the nominal values (they are
    tyre properties); the axle friction limits mu F_z follow mass and CoG through
    the static axle loads.
    """

    timestep_s: float = 0.001

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0 < self.timestep_s <= 0.01, self, "timestep_s", "must be in (0, 0.01]")

def plant_vehicle(nominal: VehicleParams, params: SingleTrackPlantParams
                  ) -> tuple[VehicleParams, VehicleParams]:
    """(front-axle, rear-axle) VehicleParams the plant integrates.

    They differ only in friction_coefficient (per-axle friction); with equal front
    and rear scales both are the same object. Every factor is exact at its default
    (x * 1.0 == x, a - 0.0 == a), so default params reproduce `nominal`'s values.
    """
    p = params
    # min(T, P / w) scales linearly when both limits do: the whole map is scaled.
    motor = dataclasses.replace(nominal.motor,
                                peak_torque_nm=nominal.motor.peak_torque_nm * p.motor_torque_scale,
                                peak_power_w=nominal.motor.peak_power_w * p.motor_torque_scale)
    mu = nominal.friction_coefficient * p.friction_scale
    front = dataclasses.replace(
        nominal,
        mass_kg=nominal.mass_kg * p.mass_scale,
        yaw_inertia_kgm2=nominal.yaw_inertia_kgm2 * p.mass_scale * p.yaw_inertia_scale,
        cog_to_front_axle_m=nominal.cog_to_front_axle_m - p.cog_shift_m,
        cog_to_rear_axle_m=nominal.cog_to_rear_axle_m + p.cog_shift_m,
        friction_coefficient=mu * p.front_friction_scale,
        motor=motor,
    )
    if p.rear_friction_scale == p.front_friction_scale:
        return front, front
    return front, dataclasses.replace(front, friction_coefficient=mu * p.rear_friction_scale)


def axle_friction(vp_front: VehicleParams, vp_rear: VehicleParams) -> tuple[float, float]:
    """(mu_front, mu_rear) of the two VehicleParams plant_vehicle() returns (they differ
    only in friction_coefficient): the model's per-axle friction argument."""
    return vp_front.friction_coefficient, vp_rear.friction_coefficient


def _pose_step_function(vp: VehicleParams, h: float,
                        vp_front: VehicleParams | None = None) -> ca.Function:
    """One RK4 step of [V, beta, r, x, y, psi]; vp_front (if not vp) sets the front mu."""
    s = ca.SX.sym("s", 6)  # V, beta, r, x, y, psi
    cmd = ca.SX.sym("cmd", 2)  # road-wheel angle, throttle %
    mu = None if vp_front is None or vp_front is vp else axle_friction(vp_front, vp)

    def f(s, cmd):
        v, beta, r, psi = s[0], s[1], s[2], s[5]
        fxr = vp.motor.rear_force_n(cmd[1], v)
        dyn = planar_dynamics(v, beta, r, cmd[0], fxr, vp, mu)
        return ca.vertcat(dyn, v * ca.cos(psi + beta), v * ca.sin(psi + beta), r)

    return ca.Function("single_track_step", [s, cmd], [rk4_step(f, s, cmd, h)])


def _axle_force_function(vp_front: VehicleParams, vp_rear: VehicleParams) -> ca.Function:
    """(V, beta, r, delta, throttle) -> F_yf, F_yr, F_xr, alpha_f, alpha_r (eqs. 2-4), F_zr."""
    x = ca.SX.sym("x", 5)
    fxr_demand = vp_rear.motor.rear_force_n(x[4], x[0])
    mu = axle_friction(vp_front, vp_rear)
    fyf, fyr, fxr, alpha_f, alpha_r = tyre_forces(x[0], x[1], x[2], x[3], fxr_demand, vp_rear,
                                                  mu)
    fzr = rear_axle_load_n(fyf, x[3], fxr_demand, mu[1], vp_rear)
    return ca.Function("axle_forces", [x], [ca.vertcat(fyf, fyr, fxr, alpha_f, alpha_r, fzr)])


class SingleTrackPlant(Plant):
    label = "single-track"
    capabilities = PlantCapabilities(wheel_data=True, friction_step=True, car_from_vehicle=True)

    def __init__(self, params: SingleTrackPlantParams | None = None, *,
                 vehicle: VehicleParams | None = None, seed: int = 0):
        # `vehicle` is the nominal car (the controller's model); the plant integrates
        # the perturbed one built from params, kept as front_vehicle / rear_vehicle.
        self.vehicle = vehicle or VehicleParams()
        self.params = params or SingleTrackPlantParams()
        self.timestep_s = self.params.timestep_s
        self._models = [self._model(self.params)]
        self._friction_step = FrictionStep(self.params)
        if not self._friction_step.done:  # built now: the step itself costs nothing
            self._models.append(self._model(after_friction_step(self.params)))
        self._use_model(0)
        self._sensor = DelayedNoisySensor(self.params, self.timestep_s, seed)
        self._s = np.zeros(6)
        self._cmd = np.zeros(2)
        self._t = 0.0
        self._steps = 0

    def _model(self, params):
        # both functions on buffers (Function.buffer): the same arithmetic in CasADi's
        # virtual machine, without the ~80 us of argument conversion per call that made
        # the 1 kHz steps most of a single-track run's time
        front, rear = plant_vehicle(self.vehicle, params)
        return (front, rear, BufferedFunction(_pose_step_function(rear, self.timestep_s, front)),
                BufferedFunction(_axle_force_function(front, rear)))

    def _use_model(self, i: int) -> None:
        self.front_vehicle, self.rear_vehicle, self._step, self._forces = self._models[i]

    def reset(self, state: PlanarState) -> None:
        self._friction_step.reset()
        self._use_model(0)
        self._s = np.array([state.speed_mps, state.sideslip_rad, state.yaw_rate_radps,
                            state.x_m, state.y_m, state.heading_rad], dtype=float)
        self._cmd = np.array([state.road_wheel_angle_rad, 0.0])
        self._steps = 0
        self._check()
        self._sensor.reset(self._s[:3])

    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        self._cmd = np.array(finite_command("SingleTrackPlant", road_wheel_angle_rad,
                                            throttle_pct))

    def step(self, n: int = 1) -> None:
        if self._friction_step.due(self.time_s):
            self._use_model(1)
        step = self._step
        (s_in, cmd_in), (s_out,) = step.inputs, step.outputs
        cmd_in[:] = self._cmd
        for _ in range(n):
            s_in[:] = self._s
            step.evaluate()
            # a new array each step: the delayed sensor keeps views of past states
            self._s = s_out.copy()
            self._steps += 1
            if self._sensor.delayed:
                self._sensor.record(self._s[:3])
        self._check()

    def _check(self) -> None:
        if not np.all(np.isfinite(self._s)):
            raise StateError(f"single-track plant state is not finite at t = {self.time_s:.3f} s")
        if self._s[0] < MIN_SPEED_MPS:
            raise StateError(f"single-track plant speed {self._s[0]:.3f} m/s fell below "
                             f"{MIN_SPEED_MPS} m/s (model singular near standstill)")
        if abs(self._s[1]) >= math.pi / 2:
            raise StateError(
                f"single-track plant |sideslip| reached pi/2 at t = {self.time_s:.3f} s"
            )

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
        return float(self._cmd[0])

    def measure(self) -> np.ndarray:
        """[V, beta, r] as the controller sees them: latency_s old, plus noise."""
        return self._sensor.read(self._s[:3])

    def logged_truth(self) -> tuple[float, float, float, float, float, float]:
        """Plant.logged_truth from one read of the state."""
        s = self._s.tolist()
        return (s[3], s[4], s[5], float(self._cmd[0]), s[0], s[1])

    def wheel_data(self) -> WheelData:
        """The two axles of the single-track model (the front at its static load, the
        rear with its load transfer, controller.model; no wheel speeds, so the slip ratio
        is not defined: NaN)."""
        forces = self._forces
        forces.inputs[0][:3] = self._s[:3]
        forces.inputs[0][3:] = self._cmd
        forces.evaluate()
        fyf, fyr, fxr, alpha_f, alpha_r, fzr = forces.outputs[0].tolist()
        loads = np.array([self.front_vehicle.static_front_axle_load_n, fzr])
        return WheelData(names=("front", "rear"), axles=("front", "rear"),
                         slip_ratio=np.full(2, np.nan),
                         slip_angle_rad=np.array([alpha_f, alpha_r]), normal_load_n=loads,
                         longitudinal_force_n=np.array([0.0, fxr]),
                         lateral_force_n=np.array([fyf, fyr]), in_contact=np.ones(2, bool))


SPEC = PlantSpec(
    name="single-track",
    plant_class=SingleTrackPlant,
    params_class=SingleTrackPlantParams,
    perturbations=COMMON,
    description="the controller's own single-track model with Fiala tyres, RK4 at 1 kHz "
                "(parameter mismatch only)",
)
