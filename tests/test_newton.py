"""controller.newton: the damped Newton of the equilibrium solver."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import root

from controller.equilibrium import _RESIDUAL_TOL, EquilibriumSolver
from controller.newton import newton_root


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
