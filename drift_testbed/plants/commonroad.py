"""CommonRoad's single-track drift model as a plant (`commonroad`, label "commonroad:std").

The dynamics are `vehiclemodels.vehicle_dynamics_std.vehicle_dynamics_std` of the
PyPI package commonroad-vehicle-models (TUM, Althoff and Wuersching, "CommonRoad:
Vehicle Models", 2020): a single-track model with a combined-slip Pacejka (Magic
Formula) tyre per axle, front and rear wheel-spin dynamics, longitudinal load
transfer, and a blend into a kinematic model below 0.2 m/s. This module imports
and calls it; nothing of the package is copied. docs/plants/commonroad.md has every
parameter, the choices with their measurements and the limits.

What the package gives (called every integrator stage):
- vehicle_dynamics_std(x, u, p): state x = [x, y, delta, V, psi, r, beta,
  omega_f, omega_r] (CoG position, front road-wheel angle, CoG speed, yaw, yaw rate,
  sideslip, axle wheel speeds), input u = [steering velocity, acceleration];
- the tyre set of vehiclemodels/parameters/parameters_tire.yaml (Pacejka coefficients
  of the ADAMS handbook tyre) and vehicle 2 (BMW 320i) for the wheel inertia;
- vehiclemodels.utils.tire_model for wheel_data() (the same functions the model calls).

What this module adds:
- Table I mass, yaw inertia and axle positions (VehicleParams defaults) and the
  CommonPlantParams perturbations in the package's parameter object; CoG height 0.5 m
  (the package's BMW: 0.614 m, with which the car does not power-oversteer), tyre peak
  friction 1.0 (Table I; stock 1.17 longitudinal) and the mirror-symmetric part of the
  stock tyre (r_vy1, r_by3, r_hx1 zeroed; r_vy1 is the ~300 N rear side force under
  drive), each switchable (CommonRoadPlantParams);
- the project's motor map: each 1 ms step the motor torque is
  MotorParams.motor_torque_nm(throttle, gear x omega_r) x motor_torque_scale; it enters
  the package as the acceleration input u2 = gear x T_motor / (m R_w), which the
  package turns back into the rear-wheel torque m R_w u2 (engine split T_se = 0, and
  brake split T_sb = 0 so that regeneration, throttle < 0, also acts on the rear);
  the package also takes its load transfer from u2 (see the docs: it is the
  torque-equivalent acceleration, not the measured one);
- a steering actuator like the MuJoCo car's: optional pure delay, rate limit, and a
  first-order lag (steering_bandwidth_hz) whose exact ZOH step is fed to the package
  as the steering velocity u1; the package's own steering / acceleration limits are
  opened so that only the project's actuator and motor map bind;
- aerodynamic drag at the CoG (along the velocity: only dV/dt changes);
- RK4 at the plant step with enough substeps for the stiff wheel-speed (and, at low
  speed, sideslip / yaw) dynamics, a StateError for states the model does not cover
  (non-finite, reversing, |beta| >= pi/2), measure() through DelayedNoisySensor.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import types
import typing

import casadi as ca
import numpy as np

from controller.compiled import BufferedFunction
from controller.errors import ConfigError, StateError
from controller.validation import require, require_range
from controller.vehicle import MotorParams, VehicleParams
from drift_testbed.plants.api import PlanarState, Plant, PlantCapabilities, WheelData
from drift_testbed.plants.common import (
    FrictionStep,
    SteerByWireParams,
    after_friction_step,
    finite_command,
)
from drift_testbed.plants.perturbations import COMMON
from drift_testbed.plants.registry import PlantSpec
from drift_testbed.plants.sensors import DelayedNoisySensor

#: the package's gravity (vehicle_dynamics_std uses 9.81 m/s^2 internally)
GRAVITY_MPS2 = 9.81
#: the package's v_min = v_s / 2: below it the slip angles and d(beta)/dt are zero, and
#: it is the floor of the wheel speed the slips are divided by
PACKAGE_MIN_SPEED_MPS = 0.1
#: RK4 is stable for |lambda| h < 2.78 on the real axis; keep a margin
RK4_STABLE_LAMBDA_H = 2.0
MAX_SUBSTEPS = 200


@dataclasses.dataclass(frozen=True)
class CommonRoadPlantParams(SteerByWireParams):
    """SteerByWireParams plus:

    | field | unit | meaning |
    | --- | --- | --- |
    | timestep_s | s | plant step (the loop's 1 kHz; RK4 substeps are chosen inside) |
    | cog_height_m | m | CoG height h_s of the package's load transfer |
    | tyre_mu | - | tyre peak friction p_dx1 = p_dy1; 0 = stock (1.1739 / 1.0489) |
    | tyre_mirror_symmetric | - | zero r_vy1, r_by3, r_hx1: left and right turns alike (docs) |
    | wheel_inertia_kgm2 | kg m^2 | spin inertia of each lumped axle wheel (one value for both) |
    | max_road_wheel_angle_rad | rad | road-wheel angle limit (commands are clamped to it) |

    and the steer-by-wire and drag fields of SteerByWireParams (the MuJoCo car's values).

    friction_scale multiplies the tyre's peak friction on both axles (cornering and
    slip stiffness unchanged). front_friction_scale / rear_friction_scale must stay 1:
    vehicle_dynamics_std takes one tyre parameter set for both axles.
    """

    timestep_s: float = 0.001
    # the MuJoCo car's (an EV with a floor battery); the package's BMW has h_s 0.614 m
    cog_height_m: float = 0.5
    # Table I mu = 1; the stock tyre's 1.17 longitudinal peak hides power oversteer
    tyre_mu: float = 1.0
    # on: the stock tyre's three left/right-asymmetric combined-slip terms are zeroed (its
    # ~300 N rear side force under drive among them); stock, the same throttle step spins
    # a left turn in 1.08 s and a right one in 1.79 s (docs/plants/commonroad.md)
    tyre_mirror_symmetric: bool = True
    # 2 x 1.7 kg m^2 (two BMW wheels per axle) + 0.03 kg m^2 rotor x 9^2 (the MuJoCo car's)
    wheel_inertia_kgm2: float = 5.83
    max_road_wheel_angle_rad: float = 0.6  # the MuJoCo car's steering servo range

    def __post_init__(self) -> None:
        super().__post_init__()
        require_range(self, "timestep_s", 0.0, 0.01, low_open=True, unit="s",
                      why="the plant step; RK4 substeps are chosen inside")
        require_range(self, "cog_height_m", 0.0, 1.2, unit="m", why="a road car")
        require(self.tyre_mu == 0.0 or 0.3 <= self.tyre_mu <= 2.0, self, "tyre_mu",
                f"must be 0 (stock tyre) or in [0.3, 2], got {self.tyre_mu!r}")
        require_range(self, "wheel_inertia_kgm2", 0.05, 50.0, unit="kg m^2",
                      why="a lumped axle wheel (+ motor rotor)")
        require_range(self, "max_road_wheel_angle_rad", 0.0, 1.0, low_open=True, unit="rad")
        for name in ("front_friction_scale", "rear_friction_scale"):
            require(getattr(self, name) == 1.0, self, name,
                    "must be 1 on the commonroad plant (vehicle_dynamics_std has one tyre "
                    "for both axles); use friction_scale")


# The package (vehiclemodels, with omegaconf and yaml) is imported when a CommonRoad
# plant is built, not with this module: the plant registry loads every built-in plant's
# module, and the package's import is ~0.1 CPU s of every command's start-up.
class _Package(typing.NamedTuple):
    parameters_vehicle2: typing.Callable
    tire_model: types.ModuleType
    vehicle_dynamics_std: typing.Callable


@functools.cache
def _package() -> _Package:
    """What this plant uses of vehiclemodels."""
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
    from vehiclemodels.utils import tire_model
    from vehiclemodels.vehicle_dynamics_std import vehicle_dynamics_std

    return _Package(parameters_vehicle2, tire_model, vehicle_dynamics_std)


@functools.cache
def _package_vehicle():
    """The package's vehicle 2 parameters, loaded once (never mutated: see package_params)."""
    return _package().parameters_vehicle2()


def _stiffness_terms(p, kx_per_fz: float, ky_per_fz: float) -> tuple[float, ...]:
    """The parts of CommonRoadPlant._substeps' bounds that depend on the package's
    parameters only, each the same operations in the same order as written out there
    (so the bounds' bits do not change): a, m, h_s, a + b, the static part of F_z max,
    R_w^2 K_x / F_z, I_y_w, the summed cornering stiffness and its yaw term."""
    weight = p.m * GRAVITY_MPS2
    c_sum = ky_per_fz * weight
    return (p.a, p.m, p.h_s, p.a + p.b, weight * max(p.a, p.b) / (p.a + p.b),
            p.R_w ** 2 * kx_per_fz, p.I_y_w, c_sum, c_sum * max(p.a, p.b) ** 2, p.I_z)


def package_params(params: CommonRoadPlantParams, motor: MotorParams | None = None,
                   vehicle: VehicleParams | None = None):
    """The package's VehicleParameters object the plant passes to vehicle_dynamics_std.

    A modified copy of vehicle 2 (BMW 320i): Table I mass, yaw inertia and axles with
    the perturbations, the chosen CoG height, tyre friction and wheel inertia, the
    motor's wheel radius, both torque splits on the rear, and the package's steering-
    velocity and acceleration limits opened (the project's actuator and motor bind).
    """
    vehicle = VehicleParams() if vehicle is None else vehicle
    motor = vehicle.motor if motor is None else motor
    base = _package_vehicle()
    p = params
    if p.tyre_mu == 0.0:
        mu_x, mu_y = base.tire.p_dx1, base.tire.p_dy1
    else:
        mu_x = mu_y = p.tyre_mu
    tyre_changes = {"p_dx1": mu_x * p.friction_scale, "p_dy1": mu_y * p.friction_scale}
    if p.tyre_mirror_symmetric:
        # One tyre stands for an axle's left and right tyres, which are mirror images: keep
        # only the part with F_y(-alpha) = -F_y(alpha), F_x(-alpha) = F_x(alpha) at zero
        # camber. r_vy1 makes the side force S_Vy,kappa of a slip ratio at zero slip angle
        # (~0.03 F_z: ~300 N on the driven rear axle, the same way in both turns); r_by3 and
        # r_hx1 shift alpha in the combined-slip reductions of F_y and F_x.
        tyre_changes.update(r_vy1=0.0, r_by3=0.0, r_hx1=0.0)
    tyre = dataclasses.replace(base.tire, **tyre_changes)
    limit = p.max_road_wheel_angle_rad
    # opened: the steering velocity comes from the project's actuator (never > ~80 rad/s)
    steering = dataclasses.replace(base.steering, min=-limit, max=limit,
                                   v_min=-1e6, v_max=1e6)
    # opened: the package's a_max (11.5 m/s^2, cut above v_switch like a combustion
    # engine) and v_max (50.8 m/s) would clip the project's motor map
    longitudinal = dataclasses.replace(base.longitudinal, a_max=1e6, v_max=1e6)
    return dataclasses.replace(
        base,
        m=vehicle.mass_kg * p.mass_scale,
        I_z=vehicle.yaw_inertia_kgm2 * p.mass_scale * p.yaw_inertia_scale,
        a=vehicle.cog_to_front_axle_m - p.cog_shift_m,
        b=vehicle.cog_to_rear_axle_m + p.cog_shift_m,
        h_s=p.cog_height_m,
        h_cg=p.cog_height_m,
        R_w=motor.wheel_radius_m,
        I_y_w=p.wheel_inertia_kgm2,
        T_sb=0.0,  # no friction brakes here: throttle < 0 is regeneration on the rear
        T_se=0.0,  # rear-wheel drive (the package's value)
        tire=tyre,
        steering=steering,
        longitudinal=longitudinal,
    )


@dataclasses.dataclass(frozen=True)
class AxleState:
    """Per-axle quantities in the package's definitions (front, rear arrays)."""

    slip_angle_rad: np.ndarray  # package alpha (velocity angle - wheel angle)
    slip: np.ndarray  # package s = 1 - R_w omega / max(u_w, v_min)
    wheel_speed_mps: np.ndarray  # u_w, wheel-frame longitudinal hub speed
    normal_load_n: np.ndarray
    longitudinal_force_n: np.ndarray
    lateral_force_n: np.ndarray


def axle_state(x, accel_input: float, p) -> AxleState:
    """Slips, loads and combined-slip Pacejka forces of both axles at package state x.

    The definitions of vehicle_dynamics_std (slip angles, wheel speeds, load transfer
    from the acceleration input, s = 1 - R_w omega / u_w), evaluated with the package's
    own tyre functions; tests check these forces reproduce its accelerations.
    """
    delta, v, r, beta, om_f, om_r = x[2], x[3], x[5], x[6], x[7], x[8]
    lf, lr = p.a, p.b
    vmin = PACKAGE_MIN_SPEED_MPS
    if v > vmin:
        vx = v * math.cos(beta)
        alpha_f = math.atan((v * math.sin(beta) + r * lf) / vx) - delta
        alpha_r = math.atan((v * math.sin(beta) - r * lr) / vx)
    else:
        alpha_f = alpha_r = 0.0
    fz_f = p.m * (-accel_input * p.h_s + GRAVITY_MPS2 * lr) / (lr + lf)
    fz_r = p.m * (accel_input * p.h_s + GRAVITY_MPS2 * lf) / (lr + lf)
    u_wf = max(0.0, v * math.cos(beta) * math.cos(delta)
               + (v * math.sin(beta) + lf * r) * math.sin(delta))
    u_wr = max(0.0, v * math.cos(beta))
    s_f = 1.0 - p.R_w * om_f / max(u_wf, vmin)
    s_r = 1.0 - p.R_w * om_r / max(u_wr, vmin)
    t = p.tire
    tire_model = _package().tire_model
    out = []
    for s, alpha, fz in ((s_f, alpha_f, fz_f), (s_r, alpha_r, fz_r)):
        fx0 = tire_model.formula_longitudinal(s, 0, fz, t)
        fy0, mu_y = tire_model.formula_lateral(alpha, 0, fz, t)
        fx = tire_model.formula_longitudinal_comb(s, alpha, fx0, t)
        fy = tire_model.formula_lateral_comb(s, alpha, 0, mu_y, fz, fy0, t)
        out.append((fx, fy))
    return AxleState(
        slip_angle_rad=np.array([alpha_f, alpha_r]),
        slip=np.array([s_f, s_r]),
        wheel_speed_mps=np.array([u_wf, u_wr]),
        normal_load_n=np.array([fz_f, fz_r]),
        longitudinal_force_n=np.array([out[0][0], out[1][0]]),
        lateral_force_n=np.array([out[0][1], out[1][1]]),
    )


class CommonRoadPlant(Plant):
    """vehicle_dynamics_std with the project's motor, steering actuator, drag and sensors.

    Like the MuJoCo car it is its own car: `vehicle` (the controller's model) is not
    used; Table I and the MotorParams defaults are built in, perturbed by params.
    """

    label = "commonroad:std"
    capabilities = PlantCapabilities(wheel_data=True, friction_step=True)

    def __init__(self, params: CommonRoadPlantParams | None = None, *,
                 vehicle: VehicleParams | None = None, seed: int = 0,
                 motor: MotorParams | None = None):
        self.params = CommonRoadPlantParams() if params is None else params
        if not isinstance(self.params, CommonRoadPlantParams):
            raise ConfigError("CommonRoadPlant: params must be CommonRoadPlantParams, got "
                              f"{type(params).__name__}")
        del vehicle  # the car is Table I + the package's tyre, not the controller's model
        self.vehicle = VehicleParams()
        self.motor = MotorParams() if motor is None else motor
        self.timestep_s = self.params.timestep_s
        self._dynamics = _package().vehicle_dynamics_std
        self._friction_step = FrictionStep(self.params)
        # both parameter sets built now: the step itself costs nothing
        self._package_params = [package_params(self.params, self.motor, self.vehicle)]
        if not self._friction_step.done:
            self._package_params.append(package_params(after_friction_step(self.params),
                                                       self.motor, self.vehicle))
        self.p = self._package_params[0]
        self._gear = self.motor.gear_ratio
        self._torque_scale = self.params.motor_torque_scale
        self._accel_per_torque = self._gear / (self.p.m * self.p.R_w)
        self._drag_per_mass = (0.5 * self.params.air_density_kgpm3 * self.params.drag_area_m2
                               / self.p.m)

        # The motor map itself as a compiled CasADi function called through a buffer
        # (the MuJoCo plant's way: the controller's expression, ~1 us per call).
        th, w = ca.SX.sym("throttle"), ca.SX.sym("speed")
        self._torque_fn = ca.Function("motor_torque", [th, w],
                                      [self.motor.motor_torque_nm(th, w)])
        self._torque_in = np.zeros(2)
        self._torque_out = np.zeros(1)
        # kept: its CasADi buffer must outlive the bare call taken from it
        self._torque_map = BufferedFunction(
            self._torque_fn, [self._torque_in[0:1], self._torque_in[1:2]], [self._torque_out])
        self._torque_eval = self._torque_map.evaluate

        # Steering: exact ZOH step of the first-order lag, gain per plant step
        wc = 2.0 * math.pi * self.params.steering_bandwidth_hz
        self._lag_gain = (1.0 - math.exp(-wc * self.timestep_s)) / self.timestep_s
        self._delay_steps = int(round(self.params.steering_delay_s / self.timestep_s))
        self._max_rate_step = self.params.steering_rate_limit_radps * self.timestep_s
        self._steer_limit = self.params.max_road_wheel_angle_rad

        # Stiffness bounds for the substep count (see _substeps)
        t = self.p.tire
        self._kx_per_fz = abs(t.p_kx1)  # longitudinal slip stiffness / F_z
        self._ky_per_fz = abs(t.p_ky1)  # cornering stiffness / F_z
        self._bound_params = self._bound_terms = None  # _substeps' constants, per self.p
        self._sensor = DelayedNoisySensor(self.params, self.timestep_s, seed)
        self.reset(PlanarState(speed_mps=0.0))

    # --- Plant interface ------------------------------------------------------------
    def reset(self, state: PlanarState) -> None:
        values = [getattr(state, f.name) for f in dataclasses.fields(state)]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise StateError(f"CommonRoadPlant.reset: non-finite or non-numeric state {state}")
        if state.speed_mps < 0 or abs(state.sideslip_rad) >= math.pi / 2:
            raise StateError(f"CommonRoadPlant.reset: the model needs V >= 0 and "
                             f"|beta| < pi/2, got {state}")
        self._friction_step.reset()
        p = self.p = self._package_params[0]
        v, beta, r = state.speed_mps, state.sideslip_rad, state.yaw_rate_radps
        delta = min(max(state.road_wheel_angle_rad, -self._steer_limit), self._steer_limit)
        # wheels rolling at the hub speeds (init_std's idea, with the yaw-rate term)
        u_wf = max(0.0, v * math.cos(beta) * math.cos(delta)
                   + (v * math.sin(beta) + p.a * r) * math.sin(delta))
        u_wr = max(0.0, v * math.cos(beta))
        # Python floats (a numpy scalar given here would stay in the state: see step())
        self._x = [float(a) for a in (state.x_m, state.y_m, delta, v, state.heading_rad, r,
                                      beta, u_wf / p.R_w, u_wr / p.R_w)]
        self._steer_cmd = delta
        self._steer_rl = delta
        self._delay = collections.deque([delta] * self._delay_steps)
        self._throttle = 0.0
        self._torque = 0.0
        self._accel_input = 0.0
        self._steer_rate = 0.0
        self._steps = 0
        self._sensor.reset(self._truth())

    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        delta, tau = finite_command("CommonRoadPlant", road_wheel_angle_rad, throttle_pct)
        self._steer_cmd = min(max(delta, -self._steer_limit), self._steer_limit)
        self._throttle = min(max(tau, -100.0), 100.0)

    def step(self, n: int = 1) -> None:
        if self._friction_step.due(self.time_s):
            self.p = self._package_params[1]
        h = self.timestep_s
        p = self.p
        delayed = self._sensor.delayed
        tin, tout, teval = self._torque_in, self._torque_out, self._torque_eval
        for _ in range(n):
            x = self._x
            # steering: delay -> rate limit -> first-order lag (ZOH-exact over the step)
            target = self._steer_cmd
            if self._delay_steps:
                self._delay.append(target)
                target = self._delay.popleft()
            change = min(max(target - self._steer_rl, -self._max_rate_step),
                         self._max_rate_step)
            self._steer_rl += change
            self._steer_rate = self._lag_gain * (self._steer_rl - x[2])
            # motor map on the measured rear wheel speed, held over the step
            tin[0] = self._throttle
            tin[1] = self._gear * x[8]
            teval()
            # a Python float: a numpy scalar here would make every operation of the
            # package's model a numpy scalar's (~2x slower, the same IEEE results)
            self._torque = float(tout[0]) * self._torque_scale
            self._accel_input = self._torque * self._accel_per_torque
            u = [self._steer_rate, self._accel_input]
            m = self._substeps(x)
            hs = h / m
            for _ in range(m):
                x = self._rk4(x, u, hs, p)
            self._x = x
            self._steps += 1
            if delayed:
                self._sensor.record(self._truth())
        self._check()

    def _rk4(self, x, u, h, p):
        """One classical RK4 step of the package's dynamics plus the drag on dV/dt. The
        package clamps the wheel speeds of the list it is given in place: the state gets
        a copy, the stage points (new lists) are handed over as they are. Written out
        with the same operations in the same order as a plain RK4 (tests compare)."""
        dynamics, drag = self._dynamics, self._drag_per_mass
        half, sixth = 0.5 * h, h / 6.0
        k1 = dynamics(list(x), u, p)
        k1[3] -= drag * x[3] * abs(x[3])
        y = [a + half * b for a, b in zip(x, k1, strict=True)]
        k2 = dynamics(y, u, p)
        k2[3] -= drag * y[3] * abs(y[3])
        y = [a + half * b for a, b in zip(x, k2, strict=True)]
        k3 = dynamics(y, u, p)
        k3[3] -= drag * y[3] * abs(y[3])
        y = [a + h * b for a, b in zip(x, k3, strict=True)]
        k4 = dynamics(y, u, p)
        k4[3] -= drag * y[3] * abs(y[3])
        return [a + sixth * (b + 2.0 * c + 2.0 * d + e)
                for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)]

    def _substeps(self, x) -> int:
        """RK4 substeps per plant step so that |lambda| h_sub <= 2 for the fastest mode.

        Bounds of the three fast eigenvalues of the package's model (linearised):
        wheel spin R_w^2 K_x / (I_w u_w) with K_x = p_kx1 F_z, sideslip
        (C_f + C_r) / (m V) and yaw (C_f a^2 + C_r b^2) / (I_z V) with C = p_ky1 F_z;
        F_z bounded by the weight (+ the load transfer of the input), speeds by the
        package's own 0.1 m/s floor.
        """
        if self._bound_params is not self.p:
            self._bound_params, self._bound_terms = self.p, _stiffness_terms(
                self.p, self._kx_per_fz, self._ky_per_fz)
        a, m, h_s, ab, fz_static, wheel_k, i_wheel, c_sum, c_yaw, i_z = self._bound_terms
        v = max(x[3], PACKAGE_MIN_SPEED_MPS)
        u_w = max(v * abs(math.cos(x[6])) * math.cos(x[2]) - 0.5 * abs(x[5]) * a,
                  PACKAGE_MIN_SPEED_MPS)
        fz_max = fz_static + m * abs(self._accel_input) * h_s / ab
        lam_wheel = wheel_k * fz_max / (i_wheel * u_w)
        lam_beta = c_sum / (m * v)
        lam_yaw = c_yaw / (i_z * v)
        lam = max(lam_wheel, lam_beta, lam_yaw)
        return min(MAX_SUBSTEPS, max(1, math.ceil(lam * self.timestep_s / RK4_STABLE_LAMBDA_H)))

    def _check(self) -> None:
        x = self._x
        if not all(math.isfinite(v) for v in x):
            raise StateError(f"commonroad plant state is not finite at t = {self.time_s:.3f} s")
        if x[3] < 0.0:
            raise StateError(f"commonroad plant speed {x[3]:.3f} m/s < 0 at t = "
                             f"{self.time_s:.3f} s (vehicle_dynamics_std does not reverse)")
        if abs(x[6]) >= math.pi / 2:
            raise StateError(f"commonroad plant |sideslip| reached pi/2 at t = "
                             f"{self.time_s:.3f} s (outside vehicle_dynamics_std's slip "
                             "angle definition)")

    def _truth(self) -> np.ndarray:
        return np.array([self._x[3], self._x[6], self._x[5]])

    @property
    def time_s(self) -> float:
        return self._steps * self.timestep_s

    def speed_mps(self) -> float:
        return float(self._x[3])

    def sideslip_rad(self) -> float:
        return float(self._x[6])

    def yaw_rate_radps(self) -> float:
        return float(self._x[5])

    def position_m(self) -> np.ndarray:
        return np.array(self._x[0:2])

    def heading_rad(self) -> float:
        return float(self._x[4])

    def road_wheel_angle_rad(self) -> float:
        return float(self._x[2])

    def measure(self) -> np.ndarray:
        """[V, beta, r] as the controller sees them: latency_s old, plus noise."""
        return self._sensor.read(self._truth())

    def logged_truth(self) -> tuple[float, float, float, float, float, float]:
        """Plant.logged_truth from one read of the state."""
        x = self._x  # a list (the package's)
        return (float(x[0]), float(x[1]), float(x[4]), float(x[2]), float(x[3]), float(x[6]))

    # --- extra accessors ------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The package's state vector [x, y, delta, V, psi, r, beta, omega_f, omega_r]."""
        return np.array(self._x)

    def throttle_pct(self) -> float:
        return self._throttle

    def motor_torque_nm(self) -> float:
        """Motor torque applied during the last step (before the gear)."""
        return float(self._torque)

    def motor_speed_radps(self) -> float:
        return float(self._gear * self._x[8])

    def wheel_spin_radps(self) -> np.ndarray:
        return np.array(self._x[7:9])

    def axle_state(self) -> AxleState:
        """Package-convention axle quantities with the input of the next step."""
        return axle_state(self._x, self._next_accel_input(), self.p)

    def _next_accel_input(self) -> float:
        tin = self._torque_in
        tin[0] = self._throttle
        tin[1] = self._gear * self._x[8]
        self._torque_eval()
        return float(self._torque_out[0]) * self._torque_scale * self._accel_per_torque

    def wheel_data(self) -> WheelData:
        """The two axles in the project's conventions (api.WheelData).

        Slip angle = -(package alpha) (> 0 pushes left); slip ratio =
        (omega R_w - u_w) / max(|u_w|, 0.5 m/s) with u_w the wheel-frame hub speed;
        normal loads with the package's load transfer; forces of the package's
        combined-slip tyre, in the wheel frames. Uses the torque the next step applies.
        """
        ax = self.axle_state()
        spin = np.array(self._x[7:9]) * self.p.R_w
        u_w = ax.wheel_speed_mps
        return WheelData(
            names=("front", "rear"), axles=("front", "rear"),
            slip_ratio=(spin - u_w) / np.maximum(np.abs(u_w), 0.5),
            slip_angle_rad=-ax.slip_angle_rad,
            normal_load_n=ax.normal_load_n,
            longitudinal_force_n=ax.longitudinal_force_n,
            lateral_force_n=ax.lateral_force_n,
            in_contact=ax.normal_load_n > 0.0,
        )


SPEC = PlantSpec(
    name="commonroad",
    plant_class=CommonRoadPlant,
    params_class=CommonRoadPlantParams,
    perturbations=tuple(n for n in COMMON if n not in ("front_friction", "rear_friction"))
    + ("cog_height_m", "steering_bandwidth_hz", "steering_delay_s"),
    description="CommonRoad vehicle_dynamics_std (commonroad-vehicle-models): single track, "
                "combined-slip Pacejka tyres, wheel spin, load transfer; Table I car, "
                "project motor and steer-by-wire",
)
