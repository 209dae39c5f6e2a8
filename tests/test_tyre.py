"""Fiala tyre model (eq. 2) and the rear friction circle (eq. 3)."""

import math

import numpy as np
import pytest

from controller.tyre import (
    FRICTION_RESERVE,
    fiala_lateral_force,
    friction_circle_lateral_capacity,
    saturate_longitudinal_force,
    saturation_slip_tangent,
)

C, FMAX = 132e3, 9660.0


def fy(alpha):
    return float(fiala_lateral_force(math.tan(alpha), C, FMAX))


def test_linear_region_slope_is_cornering_stiffness():
    a = 1e-5
    assert fy(a) / a == pytest.approx(C, rel=1e-3)


def test_odd_symmetry():
    for a in np.linspace(0.0, 0.6, 13):
        assert fy(-a) == pytest.approx(-fy(a), abs=1e-9)


def test_saturates_at_fmax_beyond_alpha_s():
    alpha_s = math.atan(saturation_slip_tangent(C, FMAX))
    for a in (alpha_s, alpha_s + 0.05, 0.8, 1.2):
        assert fy(a) == pytest.approx(FMAX, rel=1e-12)
    assert fy(alpha_s * 0.5) < FMAX


def test_continuous_value_and_slope_at_saturation_angle():
    zs = saturation_slip_tangent(C, FMAX)
    eps = 1e-7
    below = float(fiala_lateral_force(zs - eps, C, FMAX))
    above = float(fiala_lateral_force(zs + eps, C, FMAX))
    assert abs(above - below) < 1e-3
    slope_below = (below - float(fiala_lateral_force(zs - 2 * eps, C, FMAX))) / eps
    assert abs(slope_below) < 1.0  # N per unit tan(alpha): the kink is C^1


def test_monotone_up_to_saturation():
    alpha_s = math.atan(saturation_slip_tangent(C, FMAX))
    values = [fy(a) for a in np.linspace(0, alpha_s, 50)]
    assert all(b > a for a, b in zip(values, values[1:], strict=False))


def test_friction_circle():
    mu_fz = 9341.0
    assert float(friction_circle_lateral_capacity(0.0, mu_fz)) == pytest.approx(mu_fz)
    assert float(friction_circle_lateral_capacity(0.6 * mu_fz, mu_fz)) == pytest.approx(
        0.8 * mu_fz)


def test_longitudinal_saturation_keeps_circle_real():
    mu_fz = 9341.0
    for demand in (0.0, 4951.0, 9000.0, 20000.0, -30000.0):
        fx = float(saturate_longitudinal_force(demand, mu_fz))
        assert abs(fx) < FRICTION_RESERVE * mu_fz + 1e-9
        assert math.isfinite(float(friction_circle_lateral_capacity(fx, mu_fz)))
    # in the normal range the smooth clip changes the force by less than 1e-4 relative
    assert float(saturate_longitudinal_force(4951.0, mu_fz)) == pytest.approx(4951.0, rel=1e-4)


def fy_sliding(alpha, ratio=0.85, width=0.3):
    return float(fiala_lateral_force(math.tan(alpha), C, FMAX, ratio, width))


def test_sliding_ratio_one_is_the_paper_tyre():
    for a in np.linspace(-1.2, 1.2, 25):
        assert float(fiala_lateral_force(math.tan(a), C, FMAX, 1.0, 0.3)) == fy(a)


def test_sliding_force_equals_fiala_up_to_the_peak_then_falls_to_the_sliding_share():
    alpha_s = math.atan(saturation_slip_tangent(C, FMAX))
    for a in np.linspace(0.0, alpha_s, 20):
        assert fy_sliding(a) == pytest.approx(fy(a), rel=1e-12)
    beyond = [fy_sliding(a) for a in np.linspace(alpha_s + 0.01, 0.8, 40)]
    assert all(b < a for a, b in zip(beyond, beyond[1:], strict=False))
    assert FMAX > beyond[0] > beyond[-1] > 0.85 * FMAX
    assert fy_sliding(1.5) == pytest.approx(0.85 * FMAX, rel=0.01)
    assert fy_sliding(-0.6) == pytest.approx(-fy_sliding(0.6), abs=1e-9)


def test_sliding_force_is_c1_at_the_peak():
    zs = saturation_slip_tangent(C, FMAX)
    eps = 1e-6

    def f(z):
        return float(fiala_lateral_force(z, C, FMAX, 0.85, 0.3))

    slope_above = (f(zs + 2 * eps) - f(zs + eps)) / eps
    slope_below = (f(zs - eps) - f(zs - 2 * eps)) / eps
    assert abs(slope_above) < 1.0 and abs(slope_below) < 1.0  # N per unit tan(alpha)
