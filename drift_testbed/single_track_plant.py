"""The nominal plant: the controller's own single-track model integrated at 1 kHz.

Used for the paper's Sec. IV-A experiment (perfect model knowledge) and to
separate parameter mismatch from model mismatch in robustness studies. The
dynamics come from controller.model (one source of truth); the pose (x, y,
heading) is integrated alongside so trajectories can be drawn.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from controller.errors import StateError
from controller.model import MIN_SPEED_MPS, planar_dynamics, rk4_step
from controller.validation import check_fields, require
from controller.vehicle import VehicleParams
from drift_testbed.plant_api import PlanarState, Plant


@dataclasses.dataclass(frozen=True)
class SingleTrackPlantParams:
    """| field | unit | meaning |
    | --- | --- | --- |
    | timestep_s | s | integration step (paper: 1 kHz) |
    """

    timestep_s: float = 0.001

    def __post_init__(self) -> None:
        check_fields(self)
        require(0 < self.timestep_s <= 0.01, self, "timestep_s", "must be in (0, 0.01]")


def _pose_step_function(vp: VehicleParams, h: float) -> ca.Function:
    s = ca.SX.sym("s", 6)  # V, beta, r, x, y, psi
    cmd = ca.SX.sym("cmd", 2)  # road-wheel angle, throttle %

    def f(s, cmd):
        v, beta, r, psi = s[0], s[1], s[2], s[5]
        fxr = vp.motor.rear_force_n(cmd[1], v)
        dyn = planar_dynamics(v, beta, r, cmd[0], fxr, vp)
        return ca.vertcat(dyn, v * ca.cos(psi + beta), v * ca.sin(psi + beta), r)

    return ca.Function("single_track_step", [s, cmd], [rk4_step(f, s, cmd, h)])


class SingleTrackPlant(Plant):
    name = "single-track"

    def __init__(self, vehicle: VehicleParams | None = None,
                 params: SingleTrackPlantParams | None = None):
        self.vehicle = vehicle or VehicleParams()
        self.params = params or SingleTrackPlantParams()
        self.timestep_s = self.params.timestep_s
        self._step = _pose_step_function(self.vehicle, self.timestep_s)
        self._s = np.zeros(6)
        self._cmd = np.zeros(2)
        self._t = 0.0
        self._steps = 0

    def reset(self, state: PlanarState) -> None:
        self._s = np.array([state.speed_mps, state.sideslip_rad, state.yaw_rate_radps,
                            state.x_m, state.y_m, state.heading_rad], dtype=float)
        self._cmd = np.array([state.road_wheel_angle_rad, 0.0])
        self._steps = 0
        self._check()

    def apply(self, road_wheel_angle_rad: float, throttle_pct: float) -> None:
        self._cmd = np.array([road_wheel_angle_rad, throttle_pct], dtype=float)

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self._s = np.asarray(self._step(self._s, self._cmd)).ravel()
            self._steps += 1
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
