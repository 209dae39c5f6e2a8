"""Drift equilibria: the sanity point of the paper's model at its nominal reference,
residuals, classification."""

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest
from in_process import run_cli

from controller.equilibrium import EquilibriumSolver, drift_equilibrium
from controller.errors import ConfigError
from controller.model import planar_dynamics
from controller.vehicle import VehicleParams
from drift_testbed.controllers.assisted import _EquilibriumCache

PAPER_MODEL = VehicleParams(sliding_friction_ratio=1.0, cog_height_m=0.0)


@pytest.fixture(scope="module")
def solver():
    return EquilibriumSolver()


def test_sanity_point():
    # the paper's model (Table I, eq. (2)'s flat Fiala tyre, static loads, the rear friction
    # circle) at V = 20 m/s, beta = -0.43 rad (Cortese et al., Sec. IV-A) has one drift
    # equilibrium: r = 0.4576 rad/s, road-wheel angle -0.2894 rad, F_xr = 4951 N, a saddle
    eqs = EquilibriumSolver(PAPER_MODEL).solve(20.0, -0.43)
    assert len(eqs) == 1
    e = eqs[0]
    assert e.yaw_rate_radps == pytest.approx(0.4576, abs=5e-4)
    assert e.road_wheel_angle_rad == pytest.approx(-0.2894, abs=5e-4)
    assert e.steer_wheel_rad == pytest.approx(-6.03, abs=0.01)
    assert e.rear_force_n == pytest.approx(4951, rel=2e-3)
    assert abs(e.steer_wheel_rad) < 3 * math.pi
    assert e.kind == "saddle" and not e.stable


def test_a_rear_sliding_below_its_peak_moves_the_drift_point(solver):
    # The default tyre falls beyond its peak (VehicleParams.sliding_friction_ratio): the
    # saturated rear at alpha_r ~ 0.46 rad pushes ~10 % less, so the same (V, beta) comes
    # with less yaw rate, more counter-steer and a faster-diverging unstable mode (measured
    # r 0.458 -> 0.412 rad/s, delta -0.289 -> -0.313 rad, eigenvalue 4.4 -> 5.2 1/s).
    paper = EquilibriumSolver(dataclasses.replace(PAPER_MODEL, cog_height_m=0.5)).solve(
        20.0, -0.43)[0]
    eqs = solver.solve(20.0, -0.43)
    assert len(eqs) == 1 and eqs[0].kind == "saddle"
    e = eqs[0]
    assert 0.85 * paper.yaw_rate_radps < e.yaw_rate_radps < paper.yaw_rate_radps
    assert abs(e.road_wheel_angle_rad) > abs(paper.road_wheel_angle_rad)
    assert max(ev.real for ev in e.eigenvalues) > max(ev.real for ev in paper.eigenvalues)


def test_residual_is_zero_for_every_equilibrium(solver):
    vp = VehicleParams()
    for v, beta in ((20.0, -0.43), (15.0, -0.2), (20.0, -0.05), (12.0, 0.3)):
        for e in solver.solve(v, beta):
            res = planar_dynamics(v, beta, e.yaw_rate_radps, e.road_wheel_angle_rad,
                                  e.rear_force_n, vp)
            assert np.max(np.abs(np.array(res))) < 1e-6


@pytest.mark.parametrize("v, beta", [(20.0, -0.43), (12.0, 0.6), (20.0, 0.0), (30.0, -0.1)])
def test_vectorised_screen_finds_what_one_solve_per_guess_finds(solver, v, beta):
    # the search screens its 315 guesses with one vectorised Newton; against an exact solve
    # from every guess (the method before the screen) the same roots
    vp, sp = solver.vehicle, np.array([v, beta])
    f_lim = vp.friction_coefficient * vp.static_rear_axle_load_n
    each = []
    for g in itertools.product(np.linspace(-2.0, 2.0, 9), np.linspace(-0.7, 0.7, 7),
                               np.linspace(-0.9 * f_lim, 0.9 * f_lim, 5)):
        z = solver._newton(np.array(g), sp)
        if z is not None and abs(z[1]) <= 0.7 and abs(z[2]) <= f_lim and all(
                np.max(np.abs((z - q) / [1.0, 1.0, 1e3])) > 1e-4 for q in each):
            each.append(z)
    found = [[e.yaw_rate_radps, e.road_wheel_angle_rad, e.rear_force_n]
             for e in solver.solve(v, beta)]
    assert len(found) == len(each)
    for z in sorted(each, key=lambda z: z[0]):
        assert min(np.max(np.abs((np.array(f) - z) / [1.0, 1.0, 1e3])) for f in found) < 1e-6


def test_small_sideslip_cornering_is_stable(solver):
    eqs = solver.solve(20.0, -0.05)
    assert any(e.stable and e.road_wheel_angle_rad > 0 for e in eqs)


def test_mirror_symmetry(solver):
    left = drift_equilibrium(20.0, -0.43)
    right = drift_equilibrium(20.0, 0.43)
    assert right.yaw_rate_radps == pytest.approx(-left.yaw_rate_radps, abs=1e-6)
    assert right.road_wheel_angle_rad == pytest.approx(-left.road_wheel_angle_rad, abs=1e-6)
    assert right.rear_force_n == pytest.approx(left.rear_force_n, rel=1e-6)


@pytest.mark.parametrize("v,beta", [(0.0, -0.4), (-5.0, 0.1), (20.0, 1.6), (20.0, math.nan)])
def test_out_of_range_input_raises(solver, v, beta):
    with pytest.raises(ConfigError):
        solver.solve(v, beta)


def test_cli_json():
    p = run_cli("equilibrium", "--speed", "20", "--sideslip", "-0.43", "--json")
    assert p.returncode == 0, p.stderr
    data = json.loads(p.stdout)
    e = data["equilibria"][0]
    for key in ("speed_mps", "sideslip_rad", "yaw_rate_radps", "road_wheel_angle_rad",
                "steer_wheel_rad", "throttle_pct", "rear_force_n", "eigenvalues", "stable"):
        assert key in e
    assert e["stable"] is False
    assert len(e["eigenvalues"]) == 3 and all(len(z) == 2 for z in e["eigenvalues"])


@pytest.mark.parametrize("args", [["--speed", "0", "--sideslip", "-0.43"],
                                  ["--speed", "20", "--sideslip", "1.6"],
                                  ["--speed", "20", "--sideslip", "-1.5"]])
def test_cli_bad_input_exit_2_one_line(args):
    p = run_cli("equilibrium", *args)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_equilibrium_cache_has_nothing_outside_the_model():
    from controller.equilibrium import EquilibriumSolver

    cache = _EquilibriumCache(EquilibriumSolver())
    assert cache.get(20.0, -1.58) is None
    assert cache.get(20.0, -0.3) is not None  # and it recovers inside the domain
