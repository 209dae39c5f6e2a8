"""controller.newton: the damped Newton of the equilibrium solver and the phase portrait."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import root

from controller import phase_plane
from controller.equilibrium import _RESIDUAL_TOL, EquilibriumSolver, newton_steps
from controller.newton import newton_root
from controller.vehicle import VehicleParams


def _circle_and_line(z):
    # x^2 + y^2 = 4 and x = y: roots (sqrt 2, sqrt 2) and its negative
    x, y = z
    return np.array([x * x + y * y - 4.0, x - y]), np.array([[2 * x, 2 * y], [1.0, -1.0]])


def test_a_root_is_found_from_either_side_to_the_tolerance():
    for start, sign in (([3.0, 0.5], 1.0), ([-0.5, -3.0], -1.0)):
        z = newton_root(_circle_and_line, start, 1e-12)
        assert z == pytest.approx(sign * np.sqrt([2.0, 2.0]), abs=1e-12)


def test_a_system_without_a_root_gives_none():
    # x^2 + 1 = 0 (with a second, harmless equation): no real root, the residual
    # stalls at 1 and no step can reduce it
    def no_root(z):
        return np.array([z[0] ** 2 + 1.0, z[1]]), np.array([[2 * z[0], 0.0], [0.0, 1.0]])

    assert newton_root(no_root, [0.3, 1.0], 1e-9) is None


def test_a_singular_jacobian_takes_the_least_squares_step():
    # at x = 0 the Jacobian of (x^2 - 1, y) is singular: the least-squares step solves y,
    # cannot move x off the symmetric point and the search ends without a root (no
    # exception); just off it the roots x = +-1 are found
    def parabola(z):
        return np.array([z[0] ** 2 - 1.0, z[1]]), np.array([[2 * z[0], 0.0], [0.0, 1.0]])

    assert newton_root(parabola, [0.0, 0.5], 1e-12) is None
    assert newton_root(parabola, [0.1, 0.5], 1e-12) == pytest.approx([1.0, 0.0], abs=1e-12)
    assert newton_root(parabola, [-0.1, 0.5], 1e-12) == pytest.approx([-1.0, 0.0], abs=1e-12)


def test_a_non_finite_residual_gives_none():
    def blows_up(z):
        return np.array([np.inf, 0.0]), np.eye(2)

    assert newton_root(blows_up, [1.0, 1.0], 1e-9) is None


@pytest.mark.parametrize("v, beta", [(8.0, -0.5), (17.0, -0.3), (20.0, -0.43), (25.0, 0.3),
                                     (30.0, -0.1)])
def test_the_equilibria_are_scipys_roots(v, beta):
    # from the search's own starts (its screen's near-roots): the same roots found and
    # missed as scipy's hybrid method (the solver before), within 1e-11 of them
    solver = EquilibriumSolver()
    vp, sp = solver.vehicle, np.array([v, beta])
    f_lim = vp.friction_coefficient * vp.static_rear_axle_load_n
    guesses = np.array(list(itertools.product(
        np.linspace(-2.0, 2.0, 9), np.linspace(-0.7, 0.7, 7),
        np.linspace(-0.9 * f_lim, 0.9 * f_lim, 5))))

    def fun(z):
        r, j = solver._res(z, sp)
        return np.array(r).ravel(), np.array(j)

    starts = solver._screen(guesses, sp)
    assert len(starts) >= 1
    for g in starts:
        ref = root(fun, g, jac=True, method="hybr")
        ours = newton_root(fun, g, _RESIDUAL_TOL)
        ref_ok = np.all(np.isfinite(ref.x)) and np.max(np.abs(ref.fun)) <= _RESIDUAL_TOL
        assert (ours is not None) == ref_ok
        if ref_ok:
            assert np.max(np.abs((ours - ref.x) / [1.0, 1.0, 1e3])) < 1e-11


def _isolated_hybr_equilibria(vp, speed, steer, throttle):
    """The portrait's search done with scipy's hybr (the method before), isolated roots."""
    field = phase_plane._field_function(vp, speed, steer, throttle)

    def fun(z):
        f, j = field(z)
        return np.array(f).ravel(), np.array(j)

    eqs = []
    for g in itertools.product(np.linspace(-1.0, 1.0, 9), np.linspace(-1.5, 1.5, 9)):
        sol = root(fun, np.array(g), jac=True, method="hybr")
        z = sol.x
        if not sol.success or np.max(np.abs(sol.fun)) > 1e-8:
            continue
        if abs(np.linalg.det(fun(z)[1])) < 1e-8 or not (-1 <= z[0] <= 1 and -1.5 <= z[1] <= 1.5):
            continue
        if all(np.max(np.abs(z - q)) > 1e-5 for q in eqs):
            eqs.append(z)
    return sorted(eqs, key=lambda z: z[0])


@pytest.mark.parametrize("speed, steer, throttle", [
    (20.0, -1.5, 100.0), (17.0, 2.0, 100.0), (15.0, 0.5, 30.0), (25.0, -3.0, 60.0),
    (20.0, 0.0, 0.0), (10.0, 0.0, 0.0)])
def test_the_portraits_equilibria_are_scipys_isolated_roots(speed, steer, throttle):
    # the last two coast with the wheel straight: there the field vanishes on whole
    # regions (|beta| ~0.95 rad), where hybr stopped on 2-8 points and Newton on ~40;
    # neither is an equilibrium, and the portrait shows none of them
    vp = VehicleParams()
    portrait = phase_plane.phase_portrait(vp, speed, steer, throttle)
    ours = [[e["sideslip_rad"], e["yaw_rate_radps"]] for e in portrait.equilibria]
    ref = _isolated_hybr_equilibria(vp, speed, steer, throttle)
    assert len(ours) == len(ref) >= 1
    assert np.max(np.abs(np.array(ours) - np.array(ref))) < 1e-9
    assert all(abs(e["sideslip_rad"]) < 0.9 for e in portrait.equilibria)


def test_the_screens_batched_steps_are_the_pseudo_inverses():
    # LU solves where the Jacobian is regular, the least-squares step where it is
    # singular (the pseudo-inverse did all of them before): the same steps to rounding
    rng = np.random.default_rng(5)
    jac = rng.normal(size=(300, 3, 3))
    jac[7] = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]]  # rank 2
    jac[11] = 0.0
    res = rng.normal(size=(300, 3))
    want = (np.linalg.pinv(jac) @ res[:, :, None])[:, :, 0]
    got = newton_steps(jac, res)
    assert np.allclose(got, want, rtol=1e-9, atol=1e-9)
    regular = newton_steps(np.delete(jac, [7, 11], axis=0), np.delete(res, [7, 11], axis=0))
    assert np.allclose(regular, np.delete(want, [7, 11], axis=0), rtol=1e-9, atol=1e-9)
