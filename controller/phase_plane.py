"""beta-r phase portrait of the uncontrolled single-track model (paper Fig. 4).

Speed is held fixed and the inputs (steering-wheel angle, throttle) are frozen,
so the portrait shows where the car would go if nobody acted: equilibria
(stable, saddle, unstable) and the activation line lambda * r_ss,max(beta).
"""

from __future__ import annotations

import dataclasses
import itertools

import casadi as ca
import numpy as np

from controller.model import planar_dynamics
from controller.newton import newton_root
from controller.supervisor import max_steady_yaw_rate
from controller.vehicle import VehicleParams


@dataclasses.dataclass
class PhasePortrait:
    speed_mps: float
    steer_wheel_rad: float
    throttle_pct: float
    beta: np.ndarray  # grid axes
    r: np.ndarray
    beta_dot: np.ndarray  # (len(r), len(beta))
    r_dot: np.ndarray
    equilibria: list[dict]  # {sideslip_rad, yaw_rate_radps, kind, eigenvalues}
    activation_line: np.ndarray  # lambda * r_ss,max at each beta of the grid


def _field_function(vp: VehicleParams, speed: float, steer_wheel: float, throttle: float):
    z = ca.SX.sym("z", 2)
    fxr = vp.motor.rear_force_n(throttle, speed)
    f = planar_dynamics(speed, z[0], z[1], vp.steering_ratio * steer_wheel, fxr, vp)[1:]
    return ca.Function("phase_field", [z], [f, ca.jacobian(f, z)])


def phase_portrait(vehicle: VehicleParams | None, speed_mps: float, steer_wheel_rad: float,
                   throttle_pct: float, activation_lambda: float = 0.9,
                   beta_range=(-1.0, 1.0), r_range=(-1.5, 1.5), n: int = 41,
                   equilibria: bool = True) -> PhasePortrait:
    """equilibria=False: the field and the activation line only (a caller that has the
    equilibria of a wider portrait already; the search is 81 root solves)."""
    vp = vehicle or VehicleParams()
    field = _field_function(vp, speed_mps, steer_wheel_rad, throttle_pct)
    beta = np.linspace(*beta_range, n)
    r = np.linspace(*r_range, n)
    bb, rr = np.meshgrid(beta, r)
    pts = np.vstack([bb.ravel(), rr.ravel()])
    vals = np.array(field.map(pts.shape[1])(pts)[0])
    bd, rd = vals[0].reshape(bb.shape), vals[1].reshape(bb.shape)

    def fun(z):
        f, j = field(z)
        return np.array(f).ravel(), np.array(j)

    eqs: list[np.ndarray] = []
    seeds = itertools.product(np.linspace(*beta_range, 9), np.linspace(*r_range, 9))
    for g in seeds if equilibria else ():
        z = newton_root(fun, g, 1e-8)
        # a singular Jacobian: not an isolated equilibrium but a point of a region where
        # the field vanishes (both axles' forces saturated, e.g. the coasting car at
        # |beta| ~0.95 rad), which any solver stops on somewhere. Measured on 378
        # portraits (V 8-30 m/s, wheel -4..4 rad, throttle 0-100 %): isolated roots
        # |det| >= 0.11, these <= 5e-13
        if z is None or abs(np.linalg.det(fun(z)[1])) < 1e-8:
            continue
        if not (beta_range[0] <= z[0] <= beta_range[1] and r_range[0] <= z[1] <= r_range[1]):
            continue
        if all(np.max(np.abs(z - q)) > 1e-5 for q in eqs):
            eqs.append(z)
    out = []
    for z in sorted(eqs, key=lambda z: z[0]):
        eig = np.linalg.eigvals(np.array(field(z)[1]))
        n_pos = int(np.sum(eig.real > 0))
        kind = "stable" if n_pos == 0 else ("unstable" if n_pos == 2 else "saddle")
        out.append({"sideslip_rad": float(z[0]), "yaw_rate_radps": float(z[1]), "kind": kind,
                    "eigenvalues": [[float(e.real), float(e.imag)] for e in eig]})
    fxr = float(vp.motor.rear_force_n(throttle_pct, speed_mps))
    line = np.array([activation_lambda * max_steady_yaw_rate(vp, speed_mps, b, fxr)
                     for b in beta])
    return PhasePortrait(speed_mps, steer_wheel_rad, throttle_pct, beta, r, bd, rd, out, line)
