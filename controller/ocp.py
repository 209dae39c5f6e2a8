"""The NMPC's optimal control problem, declared once (paper Sec. III-B).

    min  sum_k dt_k 1/2 ||h(xi_k, u_k, ref)||^2_W + 1/2 ||h_N(xi_N, ref)||^2_WN
    s.t. xi_0 = measured state, xi_{k+1} = Phi(xi_k, u_k, p, dt_k),
         state bounds at every node (terminal throttle bound wider), input bounds.

The residual h and the weights are written here and nowhere else: the RTI
(controller.nmpc) derives its Gauss-Newton Hessian, gradient and cost from
them, the converged IPOPT reference (controller.ocp_reference) its objective.
h_N is the part of h that does not involve the inputs.

The shooting grid: dt_0 = Ts (the input u_0 is applied for one sample), the
following intervals grow linearly so that they add up to the horizon T. With
as many intervals as samples in T the grid is the paper's uniform one.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from controller.model import (
    MIN_SPEED_MPS,
    NU,
    NX,
    front_slip_angle,
    ode_function_with_friction,
    rk4_step,
)
from controller.tyre import saturation_slip_tangent
from controller.vehicle import VehicleParams

# One row per residual entry, in the order of h: (name, weight numerator field of
# NmpcSettings, normalising maximum field, whether it is in the terminal residual h_N).
RESIDUAL_TERMS = (
    ("speed", "weight_speed", "max_speed_mps", True),
    ("sideslip", "weight_sideslip", "max_sideslip_rad", True),
    ("steer_rate", "weight_steer_rate", "max_steer_rate_radps", False),
    ("throttle_rate", "weight_throttle_rate", "max_throttle_rate_pctps", False),
    ("front_slip", "weight_front_slip", "front_slip_scale_rad", False),
    ("sideslip_rate", "weight_sideslip_rate", "max_sideslip_rate_radps", False),
    ("throttle_variation", "weight_throttle_variation", "max_throttle_pct", False),
    ("yaw_rate", "weight_yaw_rate", "yaw_rate_scale_radps", False),
)
TERMINAL = [i for i, term in enumerate(RESIDUAL_TERMS) if term[3]]
# the entries of h that are linear in (xi, u): their Gauss-Newton Hessian is constant
LINEAR_TERMS = [0, 1, 2, 3, 6]
NREF = 2  # ref = [V_ref, beta_ref]
# The model's parameters p, set every sample: an additive disturbance d on [V', beta', r']
# (the offset-free observer), each axle's friction [mu_f, mu_r] (controller.friction) and
# the throttle the throttle-variation cost anchors the plans to (the applied throttle,
# low-pass filtered; RtiNmpc.set_throttle_anchor).
ND = 3
NP = ND + 3
THROTTLE_ANCHOR = ND + 2


def residual(xi, u, ref, p, vp: VehicleParams, front_slip_fraction: float,
             max_sideslip_rate: float, yaw_rate_ratio: float, yaw_rate_on=1.0):
    """h(xi, u, ref, p) = [V - V_ref, beta - beta_ref, u_delta, u_tau, front slip excess,
    sideslip-rate excess, tau_c - throttle anchor, yaw-rate excess] (order of
    RESIDUAL_TERMS); xi, u one node (column); yaw_rate_on: 1 where the yaw-rate limit
    applies to this stage, 0 where not (Ocp.yaw_rate_on).

    The sideslip-rate term is a soft limit, Sun et al.'s restriction the paper cites:
    |d beta / dt| beyond max_sideslip_rate costs, below it nothing, so that it slows a
    car rotating into (or out of) the drift too fast without damping the hold itself.
    """
    beta_rate = ode_function_with_friction(vp)(xi, u, p[ND:ND + 2])[1] + p[1]
    return ca.vertcat(xi[0] - ref[0], xi[1] - ref[1], u[0], u[1],
                      front_slip_excess(xi, p[ND], vp, front_slip_fraction),
                      ca.fmax(0.0, ca.fabs(beta_rate) - max_sideslip_rate),
                      xi[4] - p[THROTTLE_ANCHOR],
                      yaw_rate_on * yaw_rate_excess(xi, p[ND:ND + 2], vp, yaw_rate_ratio))


def yaw_rate_excess(xi, mu, vp: VehicleParams, ratio: float):
    """How far |r| is beyond `ratio` x mu g / V, the yaw rate at which the road's grip
    can hold the car on its path (the bound an electronic stability control holds; in a
    drift, where both axles slide, the steady yaw rate is close to it).

    Why: at initiation the plants' rears let go faster (or later, then all at once) than
    the model's, and the car over-rotates before the prediction sees it: peak yaw rate
    2-3.4x the drift's, sideslip 0.15-0.2 rad past the request on most Monte-Carlo draws.
    A plan that pays for yaw rate beyond the grip's bound counter-steers as the yaw rate
    builds, not when the sideslip arrives.

    mu: the mean of the axles' estimates, but never below the vehicle's nominal friction:
    the estimate drops in the initiation's transient (a_y below mu g while the car is not
    yet sliding on both axles), and a bound below the drift's own yaw rate then holds the
    car out of the drift it was asked for (single-track Monte-Carlo: beta stuck at -0.12
    for 1.5 s, the throttle cycling 0-86 %). On a wet road the bound is therefore loose,
    which costs nothing: the estimate's own model change does the work there.
    """
    v = ca.fmax(xi[0], MIN_SPEED_MPS)
    grip = ca.fmax(0.5 * (mu[0] + mu[1]), vp.friction_coefficient)
    bound = ratio * grip * vp.gravity_mps2 / v
    return ca.fmax(0.0, ca.fabs(xi[2]) - bound)


def terminal_residual(xi, ref):
    """h_N: the speed and sideslip errors (linear)."""
    return ca.vertcat(xi[0] - ref[0], xi[1] - ref[1])


def front_slip_excess(xi, mu_front, vp: VehicleParams, fraction: float):
    """How far the front slip angle is beyond `fraction` of Fiala's saturation slip: zero
    in normal driving, the soft limit that keeps the front tyre below its peak.

    Why: beyond saturation Fiala's force is flat, so the linearised model sees no effect
    of steering there; a plan steered into deep front saturation (more steering into the
    turn than the tyre can use) stays there and the counter-steer comes late. The term
    depends on the steering angle directly, so the QP always sees the way back.
    """
    alpha = front_slip_angle(xi, vp)
    limit = fraction * ca.atan(saturation_slip_tangent(
        vp.front_cornering_stiffness_npr, mu_front * vp.static_front_axle_load_n))
    return ca.fmax(0.0, ca.fabs(alpha) - limit)


def shooting_intervals_s(sample_time_s: float, horizon_steps: int, intervals: int) -> np.ndarray:
    """dt_k, k < intervals: dt_0 = Ts, then a linear increase to a sum of horizon_steps * Ts."""
    n = intervals
    growth = 2.0 * (horizon_steps - n) * sample_time_s / (n * (n - 1))
    return sample_time_s + growth * np.arange(n)


@dataclasses.dataclass(frozen=True)
class Ocp:
    """Numbers of one OCP (see build_ocp); the symbolic parts are the functions above."""

    interval_s: np.ndarray  # dt_k, shape (N,)
    stage_weights: np.ndarray  # diag(W), order of RESIDUAL_TERMS
    terminal_weights: np.ndarray  # diag(W_N)
    state_lower: np.ndarray  # (N+1, NX), node 0 is replaced by the measured state
    state_upper: np.ndarray
    input_lower: np.ndarray  # (NU,)
    input_upper: np.ndarray
    step: ca.Function  # Phi(xi, u, p, dt) -> xi_next, p = [d (3), mu_f, mu_r, anchor]
    sample_time_s: float
    vehicle: VehicleParams
    front_slip_fraction: float
    max_sideslip_rate: float  # rad/s, where the sideslip-rate soft limit starts
    yaw_rate_ratio: float  # the yaw-rate soft limit starts at this x mu g / V
    # per stage, 1 where the yaw-rate limit applies (the stages that start within
    # nmpc.yaw_rate_horizon_s), else 0: an input of the stage functions, like dt_k.
    # Why not the whole plan: a held drift's small sideslip corrections are planned at
    # the horizon's end, through a yaw rate there that the limit then priced: the plan
    # postponed them for good (a steady 0.02 rad offset on the single-track car, which
    # is the model). The over-rotation the limit is for happens within 0.5 s.
    yaw_rate_on: np.ndarray  # shape (N,)

    @property
    def n(self) -> int:
        return len(self.interval_s)

    @property
    def node_times_s(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(self.interval_s)])

    def residual(self, xi, u, ref, p, yaw_rate_on):
        """h at one stage (see residual()); yaw_rate_on: that stage's entry of
        self.yaw_rate_on (a number or a symbol)."""
        return residual(xi, u, ref, p, self.vehicle, self.front_slip_fraction,
                        self.max_sideslip_rate, self.yaw_rate_ratio, yaw_rate_on)

    def objective(self, X, U, ref, p):
        """The cost of a trajectory X (NX, N+1), U (NU, N): the NLP objective."""
        x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
        r, pp, on = ca.SX.sym("ref", NREF), ca.SX.sym("p", NP), ca.SX.sym("yaw_rate_on")
        h = self.residual(x, u, r, pp, on)
        stage = ca.Function("stage_cost", [x, u, r, pp, on],
                            [ca.dot(ca.DM(self.stage_weights), h**2)])
        costs = stage.map(self.n)(X[:, :self.n], U, ca.repmat(ref, 1, self.n),
                                  ca.repmat(p, 1, self.n), ca.DM(self.yaw_rate_on).T)
        terminal = ca.dot(ca.DM(self.terminal_weights), terminal_residual(X[:, self.n], ref) ** 2)
        return 0.5 * (ca.dot(ca.DM(self.interval_s), costs.T) + terminal)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of w = [xi_0, u_0, xi_1, ..., xi_N] (the variable order of both solvers)."""
        n = self.n
        u_lo = np.tile(self.input_lower, (n, 1))
        u_hi = np.tile(self.input_upper, (n, 1))
        lo = np.concatenate([np.hstack([self.state_lower[:n], u_lo]).ravel(), self.state_lower[n]])
        hi = np.concatenate([np.hstack([self.state_upper[:n], u_hi]).ravel(), self.state_upper[n]])
        return lo, hi


def weights(settings) -> tuple[np.ndarray, np.ndarray]:
    """diag(W), diag(W_N): numerator / maximum ("literal") or / maximum^2 ("squared")."""
    power = 2 if settings.weight_normalisation == "squared" else 1
    w = np.array([getattr(settings, num) / getattr(settings, peak) ** power
                  for _, num, peak, _ in RESIDUAL_TERMS])
    return w, w[TERMINAL]


def interval_step_function(vp: VehicleParams, substeps: int) -> ca.Function:
    """Phi(xi, u, p, dt): ERK4 over dt (an input, so that one Function serves every
    interval of a non-uniform grid) of the model with the axle frictions p[3:5] plus the
    constant disturbance p[:3] on [V', beta', r']."""
    xi = ca.SX.sym("xi", NX)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", NP)
    dt = ca.SX.sym("dt")
    f = ode_function_with_friction(vp)

    def disturbed(x, uu):
        return f(x, uu, p[ND:ND + 2]) + ca.vertcat(p[:ND], ca.DM.zeros(NU))

    return ca.Function("Phi_dt", [xi, u, p, dt], [rk4_step(disturbed, xi, u, dt, substeps)],
                       ["xi", "u", "p", "dt"], ["xi_next"])


def nominal_parameters(vp: VehicleParams) -> np.ndarray:
    """p with no disturbance, the vehicle's friction on both axles and the anchor at 0."""
    return np.array([0.0, 0.0, 0.0, vp.friction_coefficient, vp.friction_coefficient, 0.0])


def build_ocp(settings, vehicle: VehicleParams) -> Ocp:
    s = settings
    inf = np.inf
    x_lo = np.array([-inf, -inf, -inf, -s.max_steer_wheel_rad, s.min_stage_throttle_pct])
    x_hi = np.array([inf, inf, inf, s.max_steer_wheel_rad, s.max_throttle_pct])
    n = s.shooting_intervals
    lower = np.tile(x_lo, (n + 1, 1))
    lower[n, 4] = s.min_terminal_throttle_pct
    w, w_n = weights(s)
    interval_s = shooting_intervals_s(s.sample_time_s, s.horizon_steps, n)
    starts = np.concatenate([[0.0], np.cumsum(interval_s)[:-1]])
    return Ocp(
        interval_s=interval_s,
        stage_weights=w, terminal_weights=w_n,
        state_lower=lower, state_upper=np.tile(x_hi, (n + 1, 1)),
        input_lower=np.array([-s.max_steer_rate_radps, -s.max_throttle_rate_pctps]),
        input_upper=np.array([s.max_steer_rate_radps, s.max_throttle_rate_pctps]),
        step=interval_step_function(vehicle, s.integrator_substeps),
        sample_time_s=s.sample_time_s,
        vehicle=vehicle,
        front_slip_fraction=s.front_slip_limit_fraction,
        max_sideslip_rate=s.max_sideslip_rate_radps,
        yaw_rate_ratio=s.max_yaw_rate_ratio,
        yaw_rate_on=(starts < s.yaw_rate_horizon_s - 1e-12).astype(float),
    )
