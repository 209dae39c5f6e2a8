"""Drift-equilibrium solver: every steady state (r, delta, F_xr) for a given V and beta.

Steady state means dV/dt = dbeta/dt = dr/dt = 0 in eqs. (1a-1c) with fixed
road-wheel angle and rear force. For a (V, beta) pair the three equations
have three unknowns (r, delta, F_xr); they can have several solutions, so we
start a Newton solve from a grid of guesses and keep the distinct roots.

Stability is judged on the open-loop system with the *driver's* inputs held
(steering wheel angle and throttle fixed, so F_xr follows the motor map as V
changes): the eigenvalues of d[V', beta', r'] / d[V, beta, r].
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import casadi as ca
import numpy as np

from controller.compiled import BufferedFunction, buffered_call
from controller.errors import ConfigError
from controller.model import NU, NX, planar_dynamics, velocity_form_ode
from controller.newton import newton_root
from controller.vehicle import VehicleParams

_RESIDUAL_TOL = 1e-7
_DEDUPE_TOL = 1e-4
_SCREEN_ITERATIONS = 40
_SCREEN_TOL = 1e-4


@dataclasses.dataclass(frozen=True)
class Equilibrium:
    speed_mps: float
    sideslip_rad: float
    yaw_rate_radps: float
    road_wheel_angle_rad: float
    steer_wheel_rad: float
    throttle_pct: float
    rear_force_n: float
    eigenvalues: tuple[complex, ...]

    @property
    def stable(self) -> bool:
        return all(e.real < 0 for e in self.eigenvalues)

    @property
    def kind(self) -> str:
        n_pos = sum(e.real > 0 for e in self.eigenvalues)
        if n_pos == 0:
            return "stable"
        if n_pos == len(self.eigenvalues):
            return "unstable"
        return "saddle"

    @property
    def state(self) -> np.ndarray:
        """Velocity-form state [V, beta, r, delta_c, tau_c]."""
        return np.array([self.speed_mps, self.sideslip_rad, self.yaw_rate_radps,
                         self.steer_wheel_rad, self.throttle_pct])

    def to_json(self) -> dict:
        return {
            "speed_mps": self.speed_mps,
            "sideslip_rad": self.sideslip_rad,
            "yaw_rate_radps": self.yaw_rate_radps,
            "road_wheel_angle_rad": self.road_wheel_angle_rad,
            "steer_wheel_rad": self.steer_wheel_rad,
            "throttle_pct": self.throttle_pct,
            "rear_force_n": self.rear_force_n,
            "eigenvalues": [[e.real, e.imag] for e in self.eigenvalues],
            "stable": self.stable,
            "kind": self.kind,
        }


class EquilibriumSolver:
    """Builds the residual and Jacobian Functions once for a vehicle."""

    def __init__(self, vehicle: VehicleParams | None = None, compiled: bool = False):
        """compiled: the search's residual map as C (one small library per vehicle, built
        once into the cache, ~0.3 s): its 40 sweeps ~10x faster, the same numbers (the
        controller asks for it when its NMPC is compiled; without a compiler, CasADi's
        virtual machine as before)."""
        self.vehicle = vehicle or VehicleParams()
        self._compiled = compiled
        vp = self.vehicle
        sp = ca.SX.sym("sp", 2)  # V, beta
        z = ca.SX.sym("z", 3)  # r, delta, F_xr
        res = planar_dynamics(sp[0], sp[1], z[0], z[1], z[2], vp)
        # scale rows so the Newton tolerance means the same for all three
        res = res / ca.DM([1.0, 0.1, 1.0])
        self._res = ca.Function("equilibrium_residual", [z, sp], [res, ca.jacobian(res, z)])
        self._res_map, self._map_size = None, 0
        # the residual on buffers for the exact solves (track_root, _newton), on first use
        self._res_buffered: BufferedFunction | None = None
        xi = ca.SX.sym("xi", NX)
        f = velocity_form_ode(xi, ca.DM.zeros(NU), vp)[:3]
        self._jac = ca.Function("open_loop_jacobian", [xi], [ca.jacobian(f, xi[:3])])

    def jacobian(self, state) -> np.ndarray:
        """d[V', beta', r']/d[V, beta, r] at a velocity-form state, inputs held."""
        return np.array(self._jac(np.asarray(state, dtype=float)))

    def solve(self, speed_mps: float, sideslip_rad: float) -> list[Equilibrium]:
        check_operating_point(speed_mps, sideslip_rad)
        vp = self.vehicle
        sp = np.array([speed_mps, sideslip_rad])
        f_lim = vp.friction_coefficient * vp.static_rear_axle_load_n
        delta_lim = 0.7

        roots: list[np.ndarray] = []
        guesses = np.array(list(itertools.product(
            np.linspace(-2.0, 2.0, 9), np.linspace(-delta_lim, delta_lim, 7),
            np.linspace(-0.9 * f_lim, 0.9 * f_lim, 5),
        )))
        for g in self._screen(guesses, sp):
            z = self._newton(g, sp)
            if z is None:
                continue
            if abs(z[1]) > delta_lim or abs(z[2]) > f_lim:
                continue
            if all(np.max(np.abs((z - q) / [1.0, 1.0, 1e3])) > _DEDUPE_TOL for q in roots):
                roots.append(z)
        roots.sort(key=lambda z: z[0])
        return [self._equilibrium(speed_mps, sideslip_rad, z) for z in roots]

    def track(self, speed_mps: float, sideslip_rad: float, guess: Equilibrium | None):
        """One Newton solve from a nearby equilibrium (fast, for references that move
        smoothly); falls back to the full search, returns None if there is none."""
        if guess is not None:
            z = self._newton(_root(guess), np.array([speed_mps, sideslip_rad]))
            if z is not None:
                return self._equilibrium(speed_mps, sideslip_rad, z)
        return pick_drift(self.solve(speed_mps, sideslip_rad), sideslip_rad)

    def track_root(self, speed_mps: float, sideslip_rad: float,
                   z0: np.ndarray | None) -> np.ndarray | None:
        """[r, delta, F_xr] of the equilibrium track() finds from a nearby root z0 (None:
        the full search), without its eigenvalues (~0.4 ms of each of track()'s): the exact
        solve alone, for a reference that moves every few samples. It lands on scipy's
        root up to rounding (tests/test_fast_paths.py); where it does not converge, the
        full search decides."""
        if z0 is not None:
            z = self._newton(np.asarray(z0, dtype=float), np.array([speed_mps, sideslip_rad]))
            if z is not None:
                return z
        eq = pick_drift(self.solve(speed_mps, sideslip_rad), sideslip_rad)
        return None if eq is None else _root(eq)

    def _screen(self, guesses: np.ndarray, sp: np.ndarray) -> np.ndarray:
        """Plain Newton from every guess at once (one vectorised residual call per
        iteration), then each distinct near-root once: the end points for the exact
        solve. Why: 315 separate exact solves took ~1 s, the stall a controller paid at
        activation; this is ~14 CPU ms and finds the same roots (tests/test_equilibrium.py)."""
        n = len(guesses)
        if self._res_map is None or self._map_size != n:
            self._res_map, self._map_size = self._screen_function(n), n
        f, (z_in, sp_in), (r_out, j_out) = self._res_map
        sp_in[:] = np.tile(sp, n)  # the map's inputs and outputs: columns side by side
        z = guesses.T.copy()  # (3, n)
        step_cap = np.array([[2.0], [0.5], [5e3]])  # per iteration: r, delta, F_xr
        for _ in range(_SCREEN_ITERATIONS):
            z_in[:] = z.ravel(order="F")
            f()
            r, j = r_out.reshape(3, n, order="F"), j_out.reshape(3, 3 * n, order="F")
            jac = j.reshape(3, n, 3).transpose(1, 0, 2)  # (n, 3, 3)
            dz = newton_steps(jac, r.T).T
            z = z - np.clip(np.nan_to_num(dz, nan=0.0), -step_cap, step_cap)
        z_in[:] = z.ravel(order="F")
        f()
        r = r_out.reshape(3, n, order="F")
        near = np.isfinite(r).all(0) & (np.max(np.abs(r), 0) < _SCREEN_TOL)
        picked: list[np.ndarray] = []
        for zk in z.T[near]:
            if all(np.max(np.abs((zk - q) / [1.0, 1.0, 1e3])) > _DEDUPE_TOL for q in picked):
                picked.append(zk)
        return np.array(picked).reshape(-1, 3)

    def _screen_function(self, n: int):
        """(call, inputs, outputs) of the residual at n points at once, on buffers: the
        compiled map if asked for and a compiler is there, else CasADi's virtual machine
        (~0.5 ms a sweep less than calling the map on numpy arrays). The C performs the
        virtual machine's operations in its order: the same bits
        (tests/test_fast_paths_loop.py)."""
        mapped = self._res.map(n)
        if not self._compiled:
            return buffered_call(mapped, compiled=False)
        ins = mapped.mx_in()  # named, for the library
        return buffered_call(ca.Function("equilibrium_screen", ins, mapped.call(ins)),
                             compiled=True, interpreted=mapped)

    def _newton(self, z0: np.ndarray, sp: np.ndarray) -> np.ndarray | None:
        """A root of the residual from z0 = [r, delta, F_xr], or None (the residual on
        buffers: the same numbers as calling it, ~1 us instead of ~30 us a call)."""
        if self._res_buffered is None:
            self._res_buffered = BufferedFunction(self._res)
        f = self._res_buffered
        (z_in, sp_in), (res, jac) = f.inputs, f.outputs
        sp_in[:] = sp

        def fun(z):
            z_in[:] = z
            f()
            return res.copy(), jac.reshape(3, 3, order="F").copy()

        return newton_root(fun, z0, _RESIDUAL_TOL)

    def _equilibrium(self, speed, sideslip, z) -> Equilibrium:
        vp = self.vehicle
        r, delta, fxr = (float(v) for v in z)
        throttle = vp.motor.throttle_for_force(fxr, speed)
        steer_wheel = delta / vp.steering_ratio
        eig = np.linalg.eigvals(self.jacobian([speed, sideslip, r, steer_wheel, throttle]))
        eig = tuple(sorted((complex(e) for e in eig), key=lambda e: (e.real, e.imag)))
        return Equilibrium(speed, sideslip, r, delta, steer_wheel, throttle, fxr, eig)


def newton_steps(jac: np.ndarray, res: np.ndarray) -> np.ndarray:
    """The Newton steps J^-1 r of a batch, jac (n, 3, 3) and res (n, 3) -> (n, 3): numpy's
    batched LU solve, and the least-squares step (pseudo-inverse) for a singular Jacobian.
    The pseudo-inverse of all of them (their SVDs) made a search 45 CPU ms instead of 14."""
    with np.errstate(all="ignore"):
        try:
            return np.linalg.solve(jac, res[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:  # one singular matrix fails the whole batch
            pass
        det = np.linalg.det(jac)
        singular = ~np.isfinite(det) | (det == 0.0)
        out = np.empty_like(res)
        out[singular] = (np.linalg.pinv(jac[singular]) @ res[singular][:, :, None])[:, :, 0]
        try:
            out[~singular] = np.linalg.solve(jac[~singular], res[~singular][:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:  # a pivot that the determinant did not show
            out[~singular] = (np.linalg.pinv(jac[~singular])
                              @ res[~singular][:, :, None])[:, :, 0]
        return out


def _root(eq: Equilibrium) -> np.ndarray:
    """The unknowns [r, delta, F_xr] of an equilibrium."""
    return np.array([eq.yaw_rate_radps, eq.road_wheel_angle_rad, eq.rear_force_n])


def in_domain(speed_mps: float, sideslip_rad: float) -> bool:
    """Whether (V, beta) is a point the solver takes (check_operating_point's test)."""
    return (math.isfinite(speed_mps) and math.isfinite(sideslip_rad) and speed_mps > 0
            and abs(sideslip_rad) < math.pi / 2)


def check_operating_point(speed_mps: float, sideslip_rad: float) -> None:
    if in_domain(speed_mps, sideslip_rad):
        return
    if not (math.isfinite(speed_mps) and math.isfinite(sideslip_rad)):
        raise ConfigError("speed and sideslip must be finite numbers")
    if speed_mps <= 0:
        raise ConfigError(f"speed must be > 0 m/s, got {speed_mps}")
    if abs(sideslip_rad) >= math.pi / 2:
        raise ConfigError(f"|sideslip| must be < pi/2 rad, got {sideslip_rad}")


def pick_drift(eqs: list[Equilibrium], sideslip_rad: float) -> Equilibrium | None:
    """The drift equilibrium among eqs: counter-steer (sign(delta) = sign(beta)) preferred,
    then the smallest throttle; None if eqs is empty."""
    candidates = [e for e in eqs if e.road_wheel_angle_rad * sideslip_rad > 0] or eqs
    return min(candidates, key=lambda e: abs(e.throttle_pct)) if candidates else None


def drift_equilibrium(speed_mps: float, sideslip_rad: float,
                      vehicle: VehicleParams | None = None) -> Equilibrium:
    """The drift equilibrium (the one with counter-steer: sign(delta) = sign(beta))."""
    eq = pick_drift(EquilibriumSolver(vehicle).solve(speed_mps, sideslip_rad), sideslip_rad)
    if eq is None:
        raise ConfigError(f"no equilibrium at V = {speed_mps} m/s, beta = {sideslip_rad} rad")
    return eq
