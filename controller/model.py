"""Single-track vehicle model (paper Sec. II, eqs. 1-4) in velocity form (Sec. III-B).

This module is the one source of truth for the prediction model: the NMPC,
the single-track plant, the drift-equilibrium solver and the phase-plane tool
all build their CasADi Functions from `planar_dynamics` / `velocity_form_ode`.

State  xi = [V, beta, r, delta_c, tau_c]
            (m/s, rad, rad/s, steering-wheel rad, throttle %)
Input  u  = [u_delta, u_tau]  (rad/s of steering wheel, %/s)
Road-wheel angle delta = kappa_delta * delta_c.

Guards (so the solver always sees finite values and derivatives):
- V is floored at MIN_SPEED_MPS and the longitudinal velocity V cos(beta) at
  MIN_LONGITUDINAL_SPEED_MPS inside the slip kinematics and in 1/(m V): the
  model is meaningless near standstill; plants and the NMPC reject such states
  with a StateError instead of silently using the floor.
- The front slip angle is clipped to +/- MAX_SLIP_ANGLE_RAD before tan().
- The rear longitudinal force is smoothly saturated below mu Fz
  (controller.tyre.saturate_longitudinal_force) so the friction circle's sqrt
  stays real and smooth; the saturated force is also the one that accelerates
  the car, as a real tyre cannot transmit more than mu Fz.
- The Fiala kink at alpha_s is C^1 by construction (controller.tyre).
"""

from __future__ import annotations

import casadi as ca

from controller.tyre import (
    fiala_lateral_force,
    friction_circle_lateral_capacity,
    saturate_longitudinal_force,
)
from controller.vehicle import VehicleParams

STATE_NAMES = ("speed_mps", "sideslip_rad", "yaw_rate_radps", "steer_wheel_rad", "throttle_pct")
INPUT_NAMES = ("steer_wheel_rate_radps", "throttle_rate_pctps")
NX = 5
NU = 2
MIN_SPEED_MPS = 1.0
MIN_LONGITUDINAL_SPEED_MPS = 0.5
MAX_SLIP_ANGLE_RAD = 1.5


def tyre_forces(speed, sideslip, yaw_rate, road_wheel_angle, rear_force_demand, vp: VehicleParams,
                mu=None):
    """Front/rear lateral forces, saturated rear force and slip angles (eqs. 2-4).

    mu: (mu_front, mu_rear), numbers or symbols (an estimate of each axle's friction,
    controller.friction); None: the vehicle's friction_coefficient on both axles.
    The rear axle's load includes the longitudinal load transfer (rear_axle_load_n).
    """
    mu_f, mu_r = (vp.friction_coefficient,) * 2 if mu is None else (mu[0], mu[1])
    alpha_f, tan_alpha_r = slip_angles(speed, sideslip, yaw_rate, road_wheel_angle, vp)
    fyf = front_lateral_force(alpha_f, mu_f, vp)
    fxr, fyr_max = rear_axle_capacity(fyf, road_wheel_angle, rear_force_demand, mu_r, vp)
    fyr = fiala_lateral_force(tan_alpha_r, vp.rear_cornering_stiffness_npr, fyr_max,
                              vp.sliding_friction_ratio, vp.sliding_slip_width)
    return fyf, fyr, fxr, alpha_f, ca.atan(tan_alpha_r)


def front_lateral_force(alpha_f, mu_front, vp: VehicleParams):
    """F_yf of eq. (2) at the front's static load."""
    return fiala_lateral_force(ca.tan(alpha_f), vp.front_cornering_stiffness_npr,
                               mu_front * vp.static_front_axle_load_n,
                               vp.sliding_friction_ratio, vp.sliding_slip_width)


# Not in the paper (static loads, eq. (3)). In a drift the body-x force m a_x = F_xr -
# F_yf sin(delta) is large (the forward part of the centripetal acceleration, V r
# sin|beta|, about 3 m/s^2, plus the throttle's), and it moves h / L of itself onto the
# rear axle: +1.5 kN of 9.3 on the CommonRoad car at 75 % throttle. With static loads the
# model's rear friction circle sqrt((mu F_zr)^2 - F_xr^2) loses side force to throttle
# about twice as fast as the car's does (4.0-4.9 kN predicted against 6.2-7.5 kN
# measured), so the plans lift and re-apply in a 1.7 s throttle cycle. Only the rear
# gets the transfer: the front keeps its static load. Taking it from the front as well
# (load conserved) puts every drift equilibrium of the Table I car at or beyond the
# front's saturation slip (alpha_f 0.200 against 0.195 rad at 17.2 m/s, -0.30 rad),
# where steering has no authority in the model, and the NMPC cycles the throttle by
# +/- 20 % even on its own model; the front's real loss is a slowly varying yaw moment
# (about 1 rad/s^2, inside the observer's 2 rad/s^2 bound) that the disturbance
# observer carries. The cost, measured: more spins at low road friction (Monte-Carlo
# 21 of 180 draws against 6), where the model, at mu = 1, trusts a little throttle to
# load the rear in the catch (below ~1.7 kN of drive force h / L mu^2 F_z > F_x) and
# lifts too little; an estimate of mu is what would close it. docs/design-choices.md.
# The transfer is computed from the rear force saturated at the static load (one
# fixed-point pass; the loop F_zr -> F_xr -> F_zr is thereby broken smoothly) and bounded
# to +/- MAX_LOAD_TRANSFER_FRACTION of the static rear load.
MAX_LOAD_TRANSFER_FRACTION = 0.8


def rear_axle_load_n(front_lateral_force_n, road_wheel_angle, rear_force_demand, mu_rear,
                     vp: VehicleParams):
    """F_zr = static load + h / L (F_xr - F_yf sin delta), bounded (comment above)."""
    fzr0 = vp.static_rear_axle_load_n
    fxr = saturate_longitudinal_force(rear_force_demand, mu_rear * fzr0)
    transfer = vp.cog_height_m / vp.wheelbase_m * (
        fxr - front_lateral_force_n * ca.sin(road_wheel_angle))
    bound = MAX_LOAD_TRANSFER_FRACTION * fzr0
    return fzr0 + ca.fmax(-bound, ca.fmin(bound, transfer))


def rear_axle_capacity(front_lateral_force_n, road_wheel_angle, rear_force_demand, mu_rear,
                       vp: VehicleParams):
    """(F_xr, F_yr,max): the rear force saturated on the transferred load and the side
    force the friction circle (eq. 3) leaves beside it."""
    mu_fzr = mu_rear * rear_axle_load_n(front_lateral_force_n, road_wheel_angle,
                                        rear_force_demand, mu_rear, vp)
    fxr = saturate_longitudinal_force(rear_force_demand, mu_fzr)
    return fxr, friction_circle_lateral_capacity(fxr, mu_fzr)


def slip_angles(speed, sideslip, yaw_rate, road_wheel_angle, vp: VehicleParams):
    """(alpha_f, tan alpha_r) of eq. (4) with the model's guards: V and V cos(beta)
    floored, alpha_f clipped to +/- MAX_SLIP_ANGLE_RAD."""
    v = ca.fmax(speed, MIN_SPEED_MPS)
    vx = ca.fmax(v * ca.cos(sideslip), MIN_LONGITUDINAL_SPEED_MPS)
    vy = v * ca.sin(sideslip)
    alpha_f = road_wheel_angle - ca.atan((vy + vp.cog_to_front_axle_m * yaw_rate) / vx)
    alpha_f = ca.fmax(-MAX_SLIP_ANGLE_RAD, ca.fmin(MAX_SLIP_ANGLE_RAD, alpha_f))
    return alpha_f, -(vy - vp.cog_to_rear_axle_m * yaw_rate) / vx


def front_slip_angle(xi, vp: VehicleParams):
    """alpha_f of eq. (4) at a velocity-form state (the expression tyre_forces uses)."""
    return slip_angles(xi[0], xi[1], xi[2], vp.steering_ratio * xi[3], vp)[0]


def planar_dynamics(speed, sideslip, yaw_rate, road_wheel_angle, rear_force_demand,
                    vp: VehicleParams, mu=None):
    """[dV/dt, dbeta/dt, dr/dt] of eqs. (1a-1c) for a road-wheel angle and a rear force."""
    fyf, fyr, fxr, _, _ = tyre_forces(
        speed, sideslip, yaw_rate, road_wheel_angle, rear_force_demand, vp, mu
    )
    return rigid_body_dynamics(speed, sideslip, yaw_rate, road_wheel_angle, fyf, fyr, fxr, vp)


def rigid_body_dynamics(speed, sideslip, yaw_rate, road_wheel_angle, fyf, fyr, fxr,
                        vp: VehicleParams):
    """Eqs. (1a-1c) for given axle forces (planar_dynamics computes them from the tyres)."""
    m, iz = vp.mass_kg, vp.yaw_inertia_kgm2
    a, b = vp.cog_to_front_axle_m, vp.cog_to_rear_axle_m
    d, beta = road_wheel_angle, sideslip
    v = ca.fmax(speed, MIN_SPEED_MPS)
    v_dot = (-fyf * ca.sin(d - beta) + fxr * ca.cos(beta) + fyr * ca.sin(beta)) / m
    lateral = fyf * ca.cos(d - beta) - fxr * ca.sin(beta) + fyr * ca.cos(beta)
    beta_dot = lateral / (m * v) - yaw_rate
    r_dot = (a * fyf * ca.cos(d) - b * fyr) / iz
    return ca.vertcat(v_dot, beta_dot, r_dot)


def velocity_form_ode(xi, u, vp: VehicleParams, mu=None):
    """d xi / dt = [eqs. (1a-1c) with delta = kappa delta_c, F_xr = motor(tau_c, V); u]."""
    speed, sideslip, yaw_rate, steer_wheel, throttle = (xi[i] for i in range(NX))
    delta = vp.steering_ratio * steer_wheel
    fxr = vp.motor.rear_force_n(throttle, speed)
    return ca.vertcat(planar_dynamics(speed, sideslip, yaw_rate, delta, fxr, vp, mu), u)


def ode_function(vp: VehicleParams) -> ca.Function:
    xi = ca.SX.sym("xi", NX)
    u = ca.SX.sym("u", NU)
    return ca.Function("f", [xi, u], [velocity_form_ode(xi, u, vp)], ["xi", "u"], ["xi_dot"])


def ode_function_with_friction(vp: VehicleParams) -> ca.Function:
    """f(xi, u, mu): the same ODE with each axle's friction mu = [mu_f, mu_r] an input."""
    xi, u, mu = ca.SX.sym("xi", NX), ca.SX.sym("u", NU), ca.SX.sym("mu", 2)
    return ca.Function("f_mu", [xi, u, mu], [velocity_form_ode(xi, u, vp, mu)],
                       ["xi", "u", "mu"], ["xi_dot"])


def rk4_step(f, x, u, h: float, steps: int = 1):
    """Explicit 4th-order Runge-Kutta over h split in `steps` substeps (inputs held)."""
    dt = h / steps
    for _ in range(steps):
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def disturbed_step_function(vp: VehicleParams, h: float, steps: int = 1) -> ca.Function:
    """Phi(xi, u, d): ERK4 of the velocity form plus a constant additive disturbance d on
    [dV/dt, dbeta/dt, dr/dt] (the offset-free NMPC option, controller.nmpc)."""
    xi = ca.SX.sym("xi", NX)
    u = ca.SX.sym("u", NU)
    d = ca.SX.sym("d", 3)
    f = ode_function(vp)

    def fd(x, uu):
        return f(x, uu) + ca.vertcat(d, ca.DM.zeros(NU))

    return ca.Function("Phi_d", [xi, u, d], [rk4_step(fd, xi, u, h, steps)],
                       ["xi", "u", "d"], ["xi_next"])


def discrete_step_function(vp: VehicleParams, h: float, steps: int = 1) -> ca.Function:
    """Phi(xi, u): ERK4 over h seconds with the input held (used by NMPC and plant)."""
    xi = ca.SX.sym("xi", NX)
    u = ca.SX.sym("u", NU)
    f = ode_function(vp)
    return ca.Function("Phi", [xi, u], [rk4_step(f, xi, u, h, steps)], ["xi", "u"], ["xi_next"])
