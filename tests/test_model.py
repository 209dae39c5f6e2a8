"""Single-track model (eqs. 1, 4) against an independent numpy evaluation and finite differences."""

import math

import casadi as ca
import numpy as np
import pytest

from controller.model import NU, NX, discrete_step_function, ode_function
from controller.vehicle import VehicleParams

VP = VehicleParams()


def reference_ode(x, u, vp=VP):
    """Written out again from the paper with numpy (no shared code but the motor map)."""
    v, beta, r, dw, tau = x
    a, b, m, iz = vp.cog_to_front_axle_m, vp.cog_to_rear_axle_m, vp.mass_kg, vp.yaw_inertia_kgm2
    g = vp.gravity_mps2
    fzf, fzr = m * g * b / (a + b), m * g * a / (a + b)
    delta = vp.steering_ratio * dw
    fxr = float(vp.motor.rear_force_n(tau, v))
    alpha_f = delta - math.atan((v * math.sin(beta) + a * r) / (v * math.cos(beta)))
    alpha_r = -math.atan((v * math.sin(beta) - b * r) / (v * math.cos(beta)))

    def fiala(alpha, c, fmax):
        t = math.tan(alpha)
        if abs(t) > 3 * fmax / c:  # beyond the peak: falls towards the sliding share
            excess = abs(t) - 3 * fmax / c
            fall = (1 - vp.sliding_friction_ratio) * (
                1 - math.exp(-(excess / vp.sliding_slip_width) ** 2))
            return fmax * math.copysign(1.0, alpha) * (1 - fall)
        return c * t - c**2 / (3 * fmax) * abs(t) * t + c**3 / (27 * fmax**2) * t**3

    fyf = fiala(alpha_f, vp.front_cornering_stiffness_npr, fzf)
    # the rear axle's load transfer h / L (m a_x), the front keeping its static load
    fzr += vp.cog_height_m / (a + b) * (fxr - fyf * math.sin(delta))
    fyr = fiala(alpha_r, vp.rear_cornering_stiffness_npr, math.sqrt(fzr**2 - fxr**2))
    vdot = (-fyf * math.sin(delta - beta) + fxr * math.cos(beta) + fyr * math.sin(beta)) / m
    lat = fyf * math.cos(delta - beta) - fxr * math.sin(beta) + fyr * math.cos(beta)
    bdot = lat / (m * v) - r
    rdot = (a * fyf * math.cos(delta) - b * fyr) / iz
    return np.array([vdot, bdot, rdot, u[0], u[1]])


STATES = [
    [20.0, -0.43, 0.4576, -6.03, 45.4],
    [15.0, 0.0, 0.0, 0.0, 0.0],
    [18.0, 0.05, 0.3, 1.5, 10.0],
    [25.0, -0.3, 0.35, -4.0, 20.0],
    [10.0, 0.2, -0.5, 2.0, 5.0],
]


@pytest.mark.parametrize("vp", [VP, VehicleParams(sliding_friction_ratio=1.0),
                                VehicleParams(sliding_friction_ratio=1.0, cog_height_m=0.0)],
                         ids=["defaults", "paper-tyre", "paper-model"])
@pytest.mark.parametrize("x", STATES)
def test_ode_matches_independent_evaluation(x, vp):
    f = ode_function(vp)
    u = [0.3, -20.0]
    got = np.array(f(x, u)).ravel()
    want = reference_ode(x, u, vp)
    # The rear force passes a smooth saturation that changes it by < 1e-4 relative
    # (< 1 N here); through 1/m and b/I_zz that is < 5e-4 in the derivatives.
    np.testing.assert_allclose(got, want, rtol=1e-3, atol=5e-4)


def test_jacobian_matches_finite_differences():
    xi, u = ca.SX.sym("xi", NX), ca.SX.sym("u", NU)
    f = ode_function(VP)
    jac = ca.Function("J", [xi, u], [ca.jacobian(f(xi, u), xi)])
    x0 = np.array(STATES[2])
    uu = np.array([0.1, 5.0])
    got = np.array(jac(x0, uu))
    fd = np.zeros((NX, NX))
    for i in range(NX):
        h = 1e-6 * max(1.0, abs(x0[i]))
        e = np.zeros(NX)
        e[i] = h
        fd[:, i] = (np.array(f(x0 + e, uu)).ravel() - np.array(f(x0 - e, uu)).ravel()) / (2 * h)
    np.testing.assert_allclose(got, fd, rtol=1e-4, atol=1e-6)


def test_guards_give_finite_values_and_derivatives_at_singular_points():
    xi, u = ca.SX.sym("xi", NX), ca.SX.sym("u", NU)
    f = ode_function(VP)
    fj = ca.Function("fj", [xi, u], [f(xi, u), ca.jacobian(f(xi, u), xi)])
    for x in ([0.0, 0.0, 0.0, 0.0, 0.0],      # standstill
              [0.2, 1.4, 2.0, 9.0, 100.0],   # near-sideways, crawling, full throttle
              [5.0, 0.0, 0.0, 0.0, 100.0]):  # demand above the rear friction limit
        val, jac = fj(x, [0.0, 0.0])
        assert np.all(np.isfinite(np.array(val))), x
        assert np.all(np.isfinite(np.array(jac))), x


def test_erk4_step_is_fourth_order():
    x0 = np.array(STATES[2])
    u = np.array([0.2, 3.0])
    fine = discrete_step_function(VP, 0.05, steps=64)(x0, u)
    errs = [float(ca.norm_2(discrete_step_function(VP, 0.05, steps=s)(x0, u) - fine))
            for s in (1, 2)]
    assert errs[0] / errs[1] > 10  # 2^4 = 16 for a 4th-order method


def test_axle_loads_from_geometry():
    total = VP.mass_kg * VP.gravity_mps2
    assert VP.static_front_axle_load_n + VP.static_rear_axle_load_n == pytest.approx(total)
    assert VP.static_front_axle_load_n == pytest.approx(total * 1.393 / 2.74)


def test_the_rear_axle_carries_the_load_transfer_and_the_front_keeps_its_load():
    import dataclasses

    from controller.model import rear_axle_load_n, tyre_forces

    vp, static = VP, dataclasses.replace(VP, cog_height_m=0.0)
    fzr0 = vp.static_rear_axle_load_n
    # straight, no drive force: no transfer
    assert float(rear_axle_load_n(0.0, 0.0, 0.0, 1.0, vp)) == fzr0
    # 5 kN of drive force at h 0.5 m, L 2.74 m: +912 N on the rear
    assert float(rear_axle_load_n(0.0, 0.0, 5e3, 1.0, vp)) == pytest.approx(
        fzr0 + 0.5 / vp.wheelbase_m * 5e3, rel=1e-3)
    # bounded: a drive force the tyre cannot transmit does not lift the front off
    assert float(rear_axle_load_n(0.0, 0.0, 1e9, 1.0, vp)) <= 1.8 * fzr0
    # in a drift at 75 % throttle the rear keeps more side force than with static loads
    # (6.8 against 4.3 kN; the CommonRoad car measured 6.2-7.5 kN, docs/design-choices.md); the
    # front's is unchanged
    x = (17.0, -0.25, 0.5, -0.1, float(vp.motor.rear_force_n(75.0, 17.0)))
    with_transfer = [float(f) for f in tyre_forces(*x, vp)]
    without = [float(f) for f in tyre_forces(*x, static)]
    assert with_transfer[0] == without[0]
    assert with_transfer[1] > 1.3 * without[1]
