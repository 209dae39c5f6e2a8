"""The OCP declaration (controller.ocp) and what the RTI derives from it."""

import casadi as ca
import numpy as np
import pytest

from controller.errors import ConfigError
from controller.model import NU, NX
from controller.nmpc import NmpcSettings, RtiNmpc
from controller.ocp import (
    RESIDUAL_TERMS,
    build_ocp,
    nominal_parameters,
    shooting_intervals_s,
    weights,
)
from controller.rti_sample import shift_matrices
from controller.vehicle import VehicleParams


def test_grid_starts_with_one_sample_and_covers_the_horizon():
    dt = shooting_intervals_s(0.01, 80, 20)
    assert dt[0] == pytest.approx(0.01)
    assert dt.sum() == pytest.approx(0.8)
    assert np.all(np.diff(dt) > 0)
    np.testing.assert_allclose(shooting_intervals_s(0.01, 80, 80), 0.01)  # the paper's grid


def test_shift_is_exact_on_a_uniform_grid_and_interpolates_on_another():
    s_x, s_u = shift_matrices(np.arange(6) * 0.01, 0.01)
    np.testing.assert_array_equal(s_x, np.eye(6)[:, 1:])
    np.testing.assert_array_equal(s_u, np.eye(5)[:, [1, 2, 3, 4, 4]])
    t = np.concatenate([[0.0], np.cumsum(shooting_intervals_s(0.01, 80, 20))])
    s_x, s_u = shift_matrices(t, 0.01)
    np.testing.assert_allclose(t @ s_x, t[:-1] + 0.01, atol=1e-12)  # linear in time: exact
    assert np.all(s_u.sum(axis=0) == 1.0)
    # the input held at t_k + Ts is that of the interval containing it
    held = t[s_u.argmax(axis=0)]
    assert np.all(held <= t[:-1] + 0.01 + 1e-12)


def test_weights_follow_the_residual_order():
    s = NmpcSettings()
    w, w_n = weights(s)
    assert [term[0] for term in RESIDUAL_TERMS] == ["speed", "sideslip", "steer_rate",
                                                    "throttle_rate", "front_slip",
                                                    "sideslip_rate", "throttle_variation",
                                                    "yaw_rate"]
    assert w[0] == pytest.approx(s.weight_speed / s.max_speed_mps**2)
    assert w[2] == pytest.approx(s.weight_steer_rate / s.max_steer_rate_radps**2)
    np.testing.assert_array_equal(w_n, w[:2])
    w_lit, _ = weights(NmpcSettings(weight_normalisation="literal"))
    assert w_lit[1] == pytest.approx(s.weight_sideslip / s.max_sideslip_rad)


def test_rti_gradient_and_cost_are_derived_from_the_declared_objective():
    nmpc = RtiNmpc(NmpcSettings(shooting_intervals=6, horizon_steps=12, jit=False))
    rng = np.random.default_rng(0)
    nmpc.reset(np.array([18.0, -0.2, 0.3, -2.0, 30.0]), (20.0, -0.43))
    X = nmpc.plan_states.T + 0.01 * rng.standard_normal((NX, nmpc.n + 1))
    U = nmpc.plan_inputs.T + rng.standard_normal((NU, nmpc.n))
    ref = np.array([20.0, -0.43])
    f = nmpc.functions
    p = nominal_parameters(VehicleParams())
    _, _, g, _, _, cost, h = f.prepare(X, U, ref, p)
    w = ca.MX.sym("w", f.nw)
    body = ca.reshape(w[:nmpc.n * (NX + NU)], NX + NU, nmpc.n)
    Xs = ca.horzcat(body[:NX, :], w[nmpc.n * (NX + NU):])
    objective = nmpc.ocp.objective(Xs, body[NX:, :], ref, p)
    w0 = np.concatenate([np.vstack([X[:, :-1], U]).T.ravel(), X[:, -1]])
    grad = ca.Function("grad", [w], [ca.gradient(objective, w), objective])
    exact, value = (np.asarray(v).ravel() for v in grad(w0))
    np.testing.assert_allclose(np.asarray(g).ravel(), exact * f.scale, rtol=1e-12, atol=1e-12)
    assert float(cost) == pytest.approx(float(value[0]), rel=1e-12)
    # Gauss-Newton Hessian = exact Hessian of the (linear-residual) objective, scaled, + reg.
    # (the default front-slip weight is 0: every residual entry is linear)
    hess = ca.Function("h", [w], [ca.hessian(objective, w)[0]])(w0)
    expected = np.asarray(hess) * np.outer(f.scale, f.scale) + 1e-6 * np.eye(f.nw)
    np.testing.assert_allclose(np.asarray(ca.DM(h).full()), expected, rtol=1e-12, atol=1e-15)


def test_front_slip_limit_gives_a_per_stage_gauss_newton_hessian():
    s = NmpcSettings(shooting_intervals=6, horizon_steps=12, jit=False, weight_front_slip=100.0)
    nmpc = RtiNmpc(s)
    nmpc.reset(np.array([18.0, -0.05, 0.3, 8.0, 90.0]), (20.0, -0.43))  # deep front slip
    X, U = nmpc.plan_states.T, nmpc.plan_inputs.T
    p = nominal_parameters(VehicleParams())
    f = nmpc.functions
    _, _, g, _, _, cost, h = f.prepare(X, U, np.array([20.0, -0.43]), p)
    # J^T W J of the whole residual, per stage, in the scaled variables
    x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
    on = ca.SX.sym("yaw_rate_on")
    res = nmpc.ocp.residual(x, u, np.array([20.0, -0.43]), p, on)
    jac = ca.Function("j", [x, u, on], [ca.jacobian(res, ca.vertcat(x, u))])
    dense = np.zeros((f.nw, f.nw))
    for k, dt in enumerate(nmpc.ocp.interval_s):
        j = np.asarray(jac(X[:, k], U[:, k], nmpc.ocp.yaw_rate_on[k]))
        o = k * (NX + NU)
        dense[o:o + NX + NU, o:o + NX + NU] = dt * j.T @ np.diag(nmpc.ocp.stage_weights) @ j
    jt = np.asarray(ca.DM(ca.jacobian(ca.vertcat(x[0] - 20.0, x[1] + 0.43), x)).full())
    dense[-NX:, -NX:] = jt.T @ np.diag(nmpc.ocp.terminal_weights) @ jt
    expected = dense * np.outer(f.scale, f.scale) + 1e-6 * np.eye(f.nw)
    got = np.asarray(ca.DM(h).full())
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    # the limit is active at that state: the stage blocks differ from the constant part
    assert np.abs(got - np.asarray(f.hessian.full())).max() > 1e-3


def test_bounds_of_both_solvers_come_from_the_declaration():
    s = NmpcSettings(shooting_intervals=5, horizon_steps=10)
    ocp = build_ocp(s, VehicleParams())
    lo, hi = ocp.bounds()
    assert lo.shape == (5 * (NX + NU) + NX,)
    assert lo[3] == -s.max_steer_wheel_rad and hi[4] == s.max_throttle_pct
    assert lo[NX] == -s.max_steer_rate_radps and hi[NX + 1] == s.max_throttle_rate_pctps
    assert lo[-1] == s.min_terminal_throttle_pct and lo[4] == s.min_stage_throttle_pct


@pytest.mark.parametrize("field,value", [("shooting_intervals", 1),
                                         ("shooting_intervals", 81),
                                         ("qp_tolerance", 0.0), ("qp_mode", "fast")])
def test_bad_grid_and_qp_settings(field, value):
    with pytest.raises(ConfigError, match=field):
        NmpcSettings(**{field: value})


def test_plan_on_the_grid_and_predictions_at_every_sample():
    nmpc = RtiNmpc(NmpcSettings(jit=False))
    s = nmpc.settings
    t = nmpc.plan_times_s
    assert t.shape == (nmpc.n + 1,) and t[0] == 0.0
    assert t[1] == pytest.approx(s.sample_time_s)
    assert t[-1] == pytest.approx(s.horizon_s)
    nmpc.reset(np.array([18.0, -0.2, 0.3, -2.0, 30.0]), (20.0, -0.43))
    nmpc.step(np.array([18.0, -0.2, 0.3, -2.0, 30.0]))
    X, plan = nmpc.predicted_states, nmpc.plan_states
    assert X.shape == (s.horizon_steps + 1, NX) and nmpc.predicted_inputs.shape == (80, NU)
    # rows k Ts that are shooting nodes are the nodes; the others lie between their neighbours
    k = np.rint(t / s.sample_time_s).astype(int)
    on_node = np.abs(k * s.sample_time_s - t) < 1e-12
    np.testing.assert_allclose(X[k[on_node]], plan[on_node], atol=1e-12)
    np.testing.assert_array_equal(nmpc.predicted_times_s, np.arange(81) * s.sample_time_s)
    j = np.searchsorted(t, 0.5) - 1
    row = X[50]
    assert np.all(row >= np.minimum(plan[j], plan[j + 1]) - 1e-12)
    assert np.all(row <= np.maximum(plan[j], plan[j + 1]) + 1e-12)


def test_qp_dynamics_are_the_jacobians_of_the_step():
    # every structural entry of dPhi/dxi, dPhi/du must reach the QP (a sparsity probed at
    # one point once dropped d r+/d beta, which is zero there)
    nmpc = RtiNmpc(NmpcSettings(shooting_intervals=6, horizon_steps=12, jit=False))
    nmpc.reset(np.array([18.0, -0.3, 0.4, -4.0, 40.0]), (20.0, -0.43))
    rng = np.random.default_rng(1)
    X = nmpc.plan_states.T + 0.01 * rng.standard_normal((NX, 7))
    U = rng.standard_normal((NU, 6)) * np.array([[1.0], [100.0]])
    p = nominal_parameters(VehicleParams())
    a = np.array(ca.DM(nmpc.functions.prepare(X, U, np.array([20.0, -0.43]), p)[0]).full())
    sx, su = np.array([1.0, 0.1, 0.1, 1.0, 10.0]), np.array([1.0, 100.0])
    st = NX + NU
    for k in range(nmpc.n):
        dt = nmpc.ocp.interval_s[k]

        def phi(x, u, dt=dt):
            return np.asarray(nmpc.ocp.step(x, u, nominal_parameters(VehicleParams()), dt)).ravel()

        z = np.concatenate([X[:, k], U[:, k]])
        fd = np.zeros((NX, st))
        for j in range(st):
            e = np.zeros(st)
            e[j] = 1e-6 * (100.0 if j == NX + 1 else 1.0)
            hi, lo = z + e, z - e
            fd[:, j] = (phi(hi[:NX], hi[NX:]) - phi(lo[:NX], lo[NX:])) / (2 * e[j])
        rows = slice(k * NX, (k + 1) * NX)
        qp_a = a[rows, k * st:k * st + NX] * sx[:, None] / sx[None, :]
        qp_b = a[rows, k * st + NX:(k + 1) * st] * sx[:, None] / su[None, :]
        np.testing.assert_allclose(np.hstack([qp_a, qp_b]), fd, atol=1e-6)
        np.testing.assert_array_equal(a[rows, (k + 1) * st:(k + 1) * st + NX], -np.eye(NX))


@pytest.mark.parametrize("intervals", [20, 80])  # the default grid and the uniform one
def test_yaw_rate_limit_covers_the_stages_that_start_within_its_horizon(intervals):
    ocp = build_ocp(NmpcSettings(shooting_intervals=intervals), VehicleParams())
    starts = ocp.node_times_s[:-1]
    np.testing.assert_array_equal(ocp.yaw_rate_on, (starts < 0.4 - 1e-12).astype(float))
    assert 0 < ocp.yaw_rate_on.sum() < intervals  # neither none nor the whole plan
