"""The double-track car's functions with the car's constants as a parameter vector, and
their compiled C library: one library for every perturbed car.

model.symbolic_car makes the car's numbers (CarConstants, without the motor map) the
entries of a symbol `car`; every function here takes it as its last input and the
plant passes model.parameters(car). A Monte-Carlo draw is then a new parameter vector,
not a new expression graph, a new code generation or a new library. The functions are
built once per (plant step, motor map) in a process; the library is compiled once into
the cache (controller/compiled.py) and loaded once per process.

Same numbers as the baked car of model.step_function(car, dt): model.py writes the
three products that CasADi's constant folding reorders for a baked car in the folded
order, so the parametric graph performs the same floating-point operations
(tests/test_double_track_stepping.py: bit for bit over the perturbation catalogue's
cars). The generated C does the operations of the graph in the graph's order (no FMA:
the build has no -march), so the compiled call equals CasADi's virtual machine on the
same graph, which is the fallback without a C compiler.
"""

from __future__ import annotations

import functools

import casadi as ca

from controller.compiled import CompiledLibrary, CompilerUnavailable
from controller.vehicle import MotorParams
from drift_testbed.plants.double_track import model

CHUNK = 10  # plant steps fused into one call (a controller sample at 100 Hz / 1 kHz)
STEP, MANY, WHEELS, RESET, CHECKS = ("double_track_step", "double_track_chunk",
                                     "double_track_wheels", "double_track_reset",
                                     "double_track_checks")


@functools.lru_cache(maxsize=8)
def functions(dt: float, motor: MotorParams) -> dict[str, ca.Function]:
    """The five functions of a plant step dt and a motor map, each (..., car):
    step (x, u) -> x+; chunk (x, u 2 x CHUNK) -> the CHUNK states after each step;
    wheels x -> 4 x 6 (model.wheel_function); reset (vx, vy, r, delta) -> 4 x 3;
    checks x -> [sum of x, speed, largest wheel surface speed, smallest mu_i / mu]."""
    k, p = model.symbolic_car(motor)
    step = model.step_function(k, dt, p)
    x = ca.SX.sym("x", model.NX)
    uk = ca.SX.sym("u", 2, CHUNK)
    states, xi = [], x
    for i in range(CHUNK):  # the steps written out: one SX graph (mapaccum, expanded)
        xi = step(xi, uk[:, i], p)
        states.append(xi)
    chunk = ca.Function(MANY, [x, uk, p], [ca.horzcat(*states)], ["x", "u", "car"],
                        ["x_next"])
    return {STEP: step, MANY: chunk, WHEELS: model.wheel_function(k, p),
            RESET: reset_function(k, p), CHECKS: check_function(k, p)}


@functools.lru_cache(maxsize=8)
def library(dt: float, motor: MotorParams) -> CompiledLibrary | None:
    """The compiled functions (None without a C compiler: the plant evaluates the same
    functions with CasADi's virtual machine)."""
    try:
        return CompiledLibrary(list(functions(dt, motor).values()), "double_track_steps")
    except (CompilerUnavailable, OSError):
        return None


def check_function(k: model.CarConstants, p: ca.SX | None = None) -> ca.Function:
    """checks of functions(); p None: a baked car's (as model.step_function)."""
    x = ca.SX.sym("x", model.NX)
    fz = model.wheel_loads(x[model.IX["ax_f"]], x[model.IX["ay_f"]], k)
    mu = model.friction_coefficients(fz, k) / model.per_wheel(k.mu_front, k.mu_rear)
    spin = ca.mmax(ca.fabs(x[6:10])) * k.wheel_radius_m
    out = ca.vertcat(ca.sum1(x), ca.sqrt(x[3] ** 2 + x[4] ** 2), spin, ca.mmin(mu))
    return ca.Function(CHECKS, [x, *model._params(p)], [out], ["x", *model._param_names(p)],
                       ["checks"])


def reset_function(k: model.CarConstants, p: ca.SX | None = None) -> ca.Function:
    """The steady motion of (vx, vy, r, delta): wheels rolling, tyres relaxed to the
    kinematic slips, per wheel [omega, kappa', tan(alpha')] (p None: a baked car's)."""
    v = ca.SX.sym("v", 4)
    steer = model._steer_vector(v[3], k)
    vxw, vyw = model.hub_velocities(v[0], v[1], v[2], steer, k)
    omega = vxw / k.wheel_radius_m
    tana = -vyw / ca.fmax(ca.fabs(vxw), k.v_min_mps)
    out = ca.horzcat(omega, ca.DM.zeros(4), tana)
    return ca.Function(RESET, [v, *model._params(p)], [out], ["v", *model._param_names(p)],
                       ["wheels"])
