"""The double-track vehicle as CasADi SX expressions: tyres, loads, one integration step.

State vector (STATE_NAMES), body frame x forward, y left, z up:

    X, Y, psi                     CoG position and heading in the world
    vx, vy, r                     CoG velocity in the body frame, yaw rate
    omega_fl .. omega_rr          wheel spin speeds
    kappa_fl .. kappa_rr          transient slip ratios kappa' (relaxation states)
    tana_fl .. tana_rr            transient lateral slips tan(alpha') (relaxation states)
    delta_rl                      road-wheel angle after delay and rate limit
    delta                         road-wheel angle after the first-order actuator
    ax_f, ay_f                    filtered CoG accelerations that set the wheel loads

Inputs: [delta_target (already delayed), throttle %].

Tyre (per wheel, wheel frame):
- transient slip (Pacejka, Tire and Vehicle Dynamics, Ch. 7, first-order
  relaxation): sigma_k dkappa'/dt = (omega r_w - v_x) - v_g kappa',
  sigma_a dtan(alpha')/dt = -v_y - v_g tan(alpha'), v_g = max(|v_x|, v_min);
  in steady state kappa' = (omega r_w - v_x) / v_g and tan(alpha') = -v_y / v_g;
  sigma = sigma_0 (dF/dslip) / K (a carcass spring in series with the contact,
  see relaxation_lengths());
- theoretical slip (brush model): s_x = kappa' / (1 + kappa'),
  s_y = tan(alpha') / (1 + kappa'), s = |(s_x, s_y)| (proportional to the slip
  velocity, so a sliding tyre pushes against its slip velocity);
- pure-slip Magic Formula in s: F(s) = D sin(C atan(B s - E (B s - atan(B s)))),
  D = mu_i F_z, mu_i = mu (1 - k_mu (F_z / F_z0 - 1)), B = K / (C D) with the
  cornering stiffness K_y = c_alpha F_z (c_alpha = Table I axle stiffness / static
  axle load) and the slip stiffness K_x = c_kappa F_z;
- combined slip by the similarity method: F_x = s_x / s F_x0(s), F_y = s_y / s F_y0(s),
  so |F| <= max(F_x0, F_y0) <= mu_i F_z.

Step (semi-implicit Euler, dt): steering; loads from the filtered accelerations;
relaxation states with the relaxation rate implicit (unconditionally stable decay);
forces from the new slips; wheel and body velocities from those forces; pose from
the new velocities; the acceleration filter last.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca

from controller.vehicle import GRAVITY_MPS2, MotorParams, VehicleParams

STATE_NAMES = (
    "X", "Y", "psi", "vx", "vy", "r",
    "omega_fl", "omega_fr", "omega_rl", "omega_rr",
    "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr",
    "tana_fl", "tana_fr", "tana_rl", "tana_rr",
    "delta_rl", "delta", "ax_f", "ay_f",
)
NX = len(STATE_NAMES)
IX = {name: i for i, name in enumerate(STATE_NAMES)}
WHEELS = ("fl", "fr", "rl", "rr")
AXLES = ("front", "front", "rear", "rear")
# Near a locked wheel (kappa' -> -1) the theoretical slip is unbounded; the force is on
# its sliding asymptote long before this (s > 10), and the direction kappa' : tan(alpha')
# does not depend on it.
MIN_SLIP_DENOMINATOR = 0.05
# s / |s| at s = 0: F(s) / s -> B C D, so the guard changes the force by O(1e-18).
MIN_SLIP_NORM = 1e-9
# Smallest relaxation length, as a share of the zero-slip one: a sliding contact patch
# follows the slip within ~tread-element transit (sigma_0 x this: 1.5 cm lateral at 0.5 m)
# rather than instantly; also keeps the decay rate finite.
MIN_RELAXATION_SHARE = 0.03
# Rolling resistance fades in below this wheel-surface speed (a smooth sign), so a
# wheel at rest is not driven backwards.
ROLLING_RESISTANCE_SPEED_MPS = 0.5


@dataclasses.dataclass(frozen=True)
class CarConstants:
    """Numbers the step bakes in (the perturbed car), derived from params by `car()`."""

    mass_kg: float
    yaw_inertia_kgm2: float
    a_m: float
    b_m: float
    cog_height_m: float
    track_width_m: float
    front_roll_share: float
    mu_front: float
    mu_rear: float
    nominal_wheel_load_front_n: float  # F_z0 of the load sensitivity (nominal car)
    nominal_wheel_load_rear_n: float
    cornering_coeff_front: float  # c_alpha = K_y / F_z, 1/rad
    cornering_coeff_rear: float
    slip_stiffness_coeff: float  # c_kappa = K_x / F_z
    lateral_c: float
    lateral_e: float
    longitudinal_c: float
    longitudinal_e: float
    load_sensitivity: float
    rolling_resistance: float
    wheel_radius_m: float
    wheel_inertia_kgm2: float
    carrier_inertia_kgm2: float
    sigma_lat_m: float
    sigma_long_m: float
    v_min_mps: float
    steer_time_constant_s: float
    steer_rate_radps: float
    load_filter_time_constant_s: float
    drag_k: float  # 0.5 rho C_d A
    motor: MotorParams
    motor_scale: float
    gravity: float = GRAVITY_MPS2

    @property
    def wheelbase_m(self) -> float:
        return self.a_m + self.b_m

    @property
    def static_wheel_loads_n(self) -> tuple[float, float]:
        """(front, rear) static load of one wheel."""
        w = self.mass_kg * self.gravity / self.wheelbase_m
        return 0.5 * w * self.b_m, 0.5 * w * self.a_m


def car(params, nominal: VehicleParams | None = None,
        motor: MotorParams | None = None) -> CarConstants:
    """The perturbed car of a DoubleTrackPlantParams (Table I + MotorParams defaults)."""
    p = params
    vp = nominal or VehicleParams()
    motor = motor or MotorParams()
    # Per-load cornering stiffness from Table I at the nominal static axle loads: the
    # axle stiffness at static load is then exactly Table I (and follows the load).
    c_front = vp.front_cornering_stiffness_npr / vp.static_front_axle_load_n
    c_rear = vp.rear_cornering_stiffness_npr / vp.static_rear_axle_load_n
    mu = vp.friction_coefficient * p.friction_scale
    return CarConstants(
        mass_kg=vp.mass_kg * p.mass_scale,
        yaw_inertia_kgm2=vp.yaw_inertia_kgm2 * p.mass_scale * p.yaw_inertia_scale,
        a_m=vp.cog_to_front_axle_m - p.cog_shift_m,
        b_m=vp.cog_to_rear_axle_m + p.cog_shift_m,
        cog_height_m=p.cog_height_m,
        track_width_m=p.track_width_m,
        front_roll_share=p.front_roll_stiffness_share,
        mu_front=mu * p.front_friction_scale,
        mu_rear=mu * p.rear_friction_scale,
        nominal_wheel_load_front_n=0.5 * vp.static_front_axle_load_n,
        nominal_wheel_load_rear_n=0.5 * vp.static_rear_axle_load_n,
        cornering_coeff_front=c_front,
        cornering_coeff_rear=c_rear,
        slip_stiffness_coeff=p.longitudinal_slip_stiffness,
        lateral_c=p.lateral_shape_factor,
        lateral_e=p.lateral_curvature_factor,
        longitudinal_c=p.longitudinal_shape_factor,
        longitudinal_e=p.longitudinal_curvature_factor,
        load_sensitivity=p.friction_load_sensitivity,
        rolling_resistance=p.rolling_resistance_coefficient,
        wheel_radius_m=p.wheel_radius_m,
        wheel_inertia_kgm2=p.wheel_inertia_kgm2,
        carrier_inertia_kgm2=p.rotor_inertia_kgm2 * motor.gear_ratio ** 2,
        sigma_lat_m=p.relaxation_length_m,
        sigma_long_m=p.longitudinal_relaxation_length_m,
        v_min_mps=p.relaxation_min_speed_mps,
        steer_time_constant_s=1.0 / (2.0 * math.pi * p.steering_bandwidth_hz),
        steer_rate_radps=p.steering_rate_limit_radps,
        load_filter_time_constant_s=p.load_transfer_time_constant_s,
        drag_k=0.5 * p.air_density_kgpm3 * p.drag_area_m2,
        motor=motor,
        motor_scale=p.motor_torque_scale,
    )


# --- pieces ------------------------------------------------------------------------
def magic_formula(s, b, c, e):
    """Pacejka's sine-arctan curve, normalised to a peak of 1 (D applied by the caller)."""
    bs = b * s
    return ca.sin(c * ca.atan(bs - e * (bs - ca.atan(bs))))


def wheel_positions(k: CarConstants) -> tuple[list[float], list[float]]:
    half = 0.5 * k.track_width_m
    return [k.a_m, k.a_m, -k.b_m, -k.b_m], [half, -half, half, -half]


def ackermann(delta, k: CarConstants):
    """(left, right) road-wheel angles whose axes meet on the rear-axle line:
    cot(d_l,r) = cot(delta) -/+ t / (2 L), written with tan so delta = 0 is regular."""
    q = 0.5 * k.track_width_m / k.wheelbase_m
    t = ca.tan(delta)
    return ca.atan(t / (1 - q * t)), ca.atan(t / (1 + q * t))


def wheel_loads(ax, ay, k: CarConstants):
    """Quasi-static normal loads (fl, fr, rl, rr), >= 0 (0: the wheel has lifted).

    Longitudinal transfer m a_x h / L; lateral transfer m a_y h / t shared between the
    axles by roll stiffness (roll centres at ground level: all transfer is elastic).
    """
    m, g, h, L = k.mass_kg, k.gravity, k.cog_height_m, k.wheelbase_m
    front = m * (g * k.b_m - ax * h) / L
    rear = m * (g * k.a_m + ax * h) / L
    # (m h) a_y, (c_rr r_w) F_z below: the order CasADi's constant folding gives a baked
    # car, so that the parametric car (symbolic_car) computes the same numbers
    lateral = (m * h) * ay / k.track_width_m
    df, dr = k.front_roll_share * lateral, (1.0 - k.front_roll_share) * lateral
    loads = ca.vertcat(0.5 * front - df, 0.5 * front + df, 0.5 * rear - dr, 0.5 * rear + dr)
    return ca.fmax(loads, 0.0)


def per_wheel(front, rear):
    """(front, front, rear, rear) as a column: a DM of floats (a baked car) or an SX of the
    parameter symbols (symbolic_car), the same graph either way."""
    return ca.vertcat(front, front, rear, rear)


def _load_factor(fz, k: CarConstants):
    """mu_i / mu of each wheel: the linear load sensitivity."""
    fz0 = per_wheel(k.nominal_wheel_load_front_n, k.nominal_wheel_load_rear_n)
    return 1.0 - k.load_sensitivity * (fz / fz0 - 1.0)


def friction_coefficients(fz, k: CarConstants):
    return per_wheel(k.mu_front, k.mu_rear) * _load_factor(fz, k)


def tyre_forces(kappa, tana, fz, k: CarConstants):
    """(F_x, F_y, mu_i) per wheel in the wheel frames from the transient slips."""
    peak, factor = per_wheel(k.mu_front, k.mu_rear), _load_factor(fz, k)
    mu = peak * factor
    c_alpha = per_wheel(k.cornering_coeff_front, k.cornering_coeff_rear)
    den = ca.fmax(1.0 + kappa, MIN_SLIP_DENOMINATOR)
    sx, sy = kappa / den, tana / den
    s = ca.fmax(ca.sqrt(sx * sx + sy * sy), MIN_SLIP_NORM)
    d = mu * fz
    # C mu_i as (C mu) x factor: what constant folding makes of C (mu x factor) for a
    # baked car (see symbolic_car)
    fx0 = magic_formula(s, k.slip_stiffness_coeff / ((k.longitudinal_c * peak) * factor),
                        k.longitudinal_c, k.longitudinal_e)
    fy0 = magic_formula(s, c_alpha / ((k.lateral_c * peak) * factor), k.lateral_c,
                        k.lateral_e)
    return d * fx0 * sx / s, d * fy0 * sy / s, mu


def relaxation_lengths(kappa, tana, fz, k: CarConstants):
    """(sigma_kappa, sigma_alpha) per wheel at the current transient slips.

    Pacejka's single-contact-point transient model: a carcass spring of constant
    stiffness C_c = K / sigma_0 in series with the contact's steady force law gives a
    relaxation length sigma = sigma_0 (dF/dslip) / K, the zero-slip value at small slip
    and shrinking to 0 where the force saturates (a sliding patch follows the slip);
    past the peak the slope is negative and MIN_RELAXATION_SHARE applies.
    """
    fx, fy, _ = tyre_forces(kappa, tana, fz, k)
    c_alpha = per_wheel(k.cornering_coeff_front, k.cornering_coeff_rear)
    slope_x = ca.diag(ca.jacobian(fx, kappa))
    slope_y = ca.diag(ca.jacobian(fy, tana))
    # K at the wheel's load; a lifted wheel (F_z = 0) has no slope and takes the minimum
    share_x = slope_x / ca.fmax(k.slip_stiffness_coeff * fz, 1.0)
    share_y = slope_y / ca.fmax(c_alpha * fz, 1.0)
    share_x = ca.fmin(ca.fmax(share_x, MIN_RELAXATION_SHARE), 1.0)
    share_y = ca.fmin(ca.fmax(share_y, MIN_RELAXATION_SHARE), 1.0)
    return k.sigma_long_m * share_x, k.sigma_lat_m * share_y


def hub_velocities(vx, vy, r, steer, k: CarConstants):
    """(v_x, v_y) of each hub in its wheel frame."""
    xs, ys = wheel_positions(k)
    vxh = vx - r * ca.vertcat(*ys)
    vyh = vy + r * ca.vertcat(*xs)
    c, s = ca.cos(steer), ca.sin(steer)
    return c * vxh + s * vyh, -s * vxh + c * vyh


def _steer_vector(delta, k: CarConstants):
    left, right = ackermann(delta, k)
    return ca.vertcat(left, right, 0.0, 0.0)


# --- the step -------------------------------------------------------------------------
def _exp(v):
    """exp of a constant (math, a baked car) or of a parameter expression (CasADi)."""
    return ca.exp(v) if isinstance(v, ca.SX) else math.exp(v)


def step_function(k: CarConstants, dt: float, p: ca.SX | None = None) -> ca.Function:
    """x_next = f(x, [delta_target, throttle]) for one step of dt; with p (symbolic_car)
    the car's constants are the third input, f(x, u, p)."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", 2)
    X, Y, psi, vx, vy, r = (x[i] for i in range(6))
    omega, kappa, tana = x[6:10], x[10:14], x[14:18]
    delta_rl, delta, ax_f, ay_f = x[18], x[19], x[20], x[21]
    target, throttle = u[0], u[1]

    # steer-by-wire: rate limit, then the actuator's first-order lag (exact for a
    # held input over the step)
    max_change = k.steer_rate_radps * dt
    delta_rl = delta_rl + ca.fmin(ca.fmax(target - delta_rl, -max_change), max_change)
    delta = delta + (1.0 - _exp(-dt / k.steer_time_constant_s)) * (delta_rl - delta)
    steer = _steer_vector(delta, k)

    fz = wheel_loads(ax_f, ay_f, k)
    vxw, vyw = hub_velocities(vx, vy, r, steer, k)
    vg = ca.fmax(ca.fabs(vxw), k.v_min_mps)
    rw = k.wheel_radius_m
    # relaxation: lengths at the step's start, explicit in the slip velocity, implicit
    # in the decay v_g / sigma (stable however short sigma gets)
    sig_k, sig_a = relaxation_lengths(kappa, tana, fz, k)
    kappa = (kappa + dt * (omega * rw - vxw) / sig_k) / (1.0 + dt * vg / sig_k)
    tana = (tana - dt * vyw / sig_a) / (1.0 + dt * vg / sig_a)
    fx, fy, _ = tyre_forces(kappa, tana, fz, k)

    # wheels: the rear pair through an open differential (equal torque; the rotor
    # inertia on the carrier couples their mean speed only)
    motor_speed = k.motor.gear_ratio * 0.5 * (omega[2] + omega[3])
    carrier_torque = k.motor.gear_ratio * k.motor_scale * k.motor.motor_torque_nm(
        throttle, motor_speed)
    roll = (k.rolling_resistance * rw) * fz * ca.tanh(omega * rw / ROLLING_RESISTANCE_SPEED_MPS)
    q = -fx * rw - roll
    j = k.wheel_inertia_kgm2
    mean_rear = (q[2] + q[3] + carrier_torque) / (2.0 * j + k.carrier_inertia_kgm2)
    half_diff = (q[2] - q[3]) / (2.0 * j)
    domega = ca.vertcat(q[0] / j, q[1] / j, mean_rear + half_diff, mean_rear - half_diff)
    omega = omega + dt * domega

    # body
    c, s = ca.cos(steer), ca.sin(steer)
    fxb, fyb = c * fx - s * fy, s * fx + c * fy
    xs, ys = wheel_positions(k)
    speed = ca.sqrt(vx * vx + vy * vy)
    ax = (ca.sum1(fxb) - k.drag_k * speed * vx) / k.mass_kg
    ay = (ca.sum1(fyb) - k.drag_k * speed * vy) / k.mass_kg
    mz = ca.dot(ca.vertcat(*xs), fyb) - ca.dot(ca.vertcat(*ys), fxb)
    r_new = r + dt * mz / k.yaw_inertia_kgm2
    # the frame's rotation over the step applied exactly (explicit Euler on the r x v
    # terms would add kinetic energy)
    ux, uy = vx + dt * ax, vy + dt * ay
    turn = -0.5 * (r + r_new) * dt
    vx_new = ux * ca.cos(turn) - uy * ca.sin(turn)
    vy_new = ux * ca.sin(turn) + uy * ca.cos(turn)
    psi_mid = psi + 0.5 * dt * r_new
    X = X + dt * (vx_new * ca.cos(psi_mid) - vy_new * ca.sin(psi_mid))
    Y = Y + dt * (vx_new * ca.sin(psi_mid) + vy_new * ca.cos(psi_mid))
    psi = psi + dt * r_new

    tau = k.load_filter_time_constant_s
    if isinstance(tau, ca.SX):  # tau = 0: -dt / 0 = -inf, exp 0, gain 1 (no filter)
        gain = ca.if_else(tau > 0, 1.0 - ca.exp(-dt / ca.fmax(tau, 1e-300)), 1.0)
    else:
        gain = 1.0 - math.exp(-dt / tau) if tau > 0 else 1.0
    ax_f = ax_f + gain * (ax - ax_f)
    ay_f = ay_f + gain * (ay - ay_f)

    x_next = ca.vertcat(X, Y, psi, vx_new, vy_new, r_new, omega, kappa, tana,
                        delta_rl, delta, ax_f, ay_f)
    return ca.Function("double_track_step", [x, u, *_params(p)], [x_next],
                       ["x", "u", *_param_names(p)], ["x_next"])


def wheel_function(k: CarConstants, p: ca.SX | None = None) -> ca.Function:
    """x -> per-wheel [kinematic slip ratio, kinematic slip angle, F_z, F_x, F_y, mu_i]
    (4 x 6) at the state x: the forces of its transient slips and filtered loads (with
    p: (x, p) -> the same)."""
    x = ca.SX.sym("x", NX)
    steer = _steer_vector(x[IX["delta"]], k)
    fz = wheel_loads(x[IX["ax_f"]], x[IX["ay_f"]], k)
    vxw, vyw = hub_velocities(x[3], x[4], x[5], steer, k)
    omega = x[6:10]
    # WheelData's definitions (plants/api.py)
    slip_ratio = (omega * k.wheel_radius_m - vxw) / ca.fmax(ca.fabs(vxw), 0.5)
    slip_angle = -ca.atan2(vyw, ca.fabs(vxw))
    fx, fy, mu = tyre_forces(x[10:14], x[14:18], fz, k)
    out = ca.horzcat(slip_ratio, slip_angle, fz, fx, fy, mu)
    return ca.Function("double_track_wheels", [x, *_params(p)], [out],
                       ["x", *_param_names(p)], ["wheels"])


# --- the car's constants as a parameter vector ---------------------------------------
#: CarConstants' numbers in the order of the parameter vector (the motor map stays an
#: expression of its MotorParams: it is the same for every perturbed car)
PARAMETER_FIELDS = tuple(f.name for f in dataclasses.fields(CarConstants) if f.name != "motor")


def symbolic_car(motor: MotorParams) -> tuple[CarConstants, ca.SX]:
    """A CarConstants whose numbers are the entries of a symbol p (PARAMETER_FIELDS): the
    functions built from it take p as an input, so one compiled library serves every
    perturbed car (parameters(car) gives p). Same expressions as a baked car; only the
    constant folding differs (tests/test_double_track_stepping.py: within 1e-12)."""
    p = ca.SX.sym("car", len(PARAMETER_FIELDS))
    k = CarConstants(motor=motor, **{name: p[i] for i, name in enumerate(PARAMETER_FIELDS)})
    return k, p


def parameters(k: CarConstants) -> list[float]:
    """The parameter vector of a car (symbolic_car's p)."""
    return [float(getattr(k, name)) for name in PARAMETER_FIELDS]


def _params(p) -> list:  # the extra input of a parametric function, none for a baked one
    return [] if p is None else [p]


def _param_names(p) -> list[str]:
    return [] if p is None else ["car"]
