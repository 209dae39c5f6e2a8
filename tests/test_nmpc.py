"""RTI NMPC on the nominal single-track plant."""

import math

import numpy as np
import pytest

from controller.equilibrium import drift_equilibrium
from controller.errors import ConfigError, StateError
from controller.model import ode_function_with_friction
from controller.nmpc import NmpcSettings, RtiNmpc
from controller.ocp_reference import IpoptOcp
from drift_testbed.controllers.integrator import CommandIntegrator
from drift_testbed.plants.api import PlanarState
from drift_testbed.plants.single_track import SingleTrackPlant

REF = (20.0, -0.43)


@pytest.fixture(scope="module")
def nmpc():
    return RtiNmpc()


@pytest.fixture(scope="module")
def eq():
    return drift_equilibrium(*REF)


def closed_loop(nmpc, x0, seconds):
    vp = nmpc.vehicle
    plant = SingleTrackPlant(vehicle=vp)
    plant.reset(PlanarState(x0[0], x0[1], x0[2], road_wheel_angle_rad=vp.steering_ratio * x0[3]))
    cmds = CommandIntegrator(nmpc.settings, x0[3], x0[4])
    nmpc.reset(np.asarray(x0, float), REF)
    infos = []
    for _ in range(int(seconds / 0.01)):
        u, info = nmpc.step(np.concatenate([plant.measure(), cmds.value]))
        infos.append(info)
        for _ in range(10):
            cmds.integrate(u, 0.001)
            plant.apply(vp.steering_ratio * cmds.steer_wheel_rad, cmds.throttle_pct)
            plant.step()
    return np.concatenate([plant.measure(), cmds.value]), infos


def test_holds_the_unstable_equilibrium_under_a_perturbation(eq):
    # the paper's structure (no soft limits): back onto the equilibrium itself
    from controller.paper import PAPER_SETTINGS

    nmpc = RtiNmpc(NmpcSettings(**PAPER_SETTINGS["nmpc"]))
    x0 = eq.state + np.array([0.3, 0.03, -0.03, 0.0, 0.0])
    x, infos = closed_loop(nmpc, x0, 4.0)
    assert abs(x[0] - 20.0) < 0.05
    assert abs(x[1] + 0.43) < 0.005
    assert abs(x[2] - eq.yaw_rate_radps) < 0.005
    assert all(i.success for i in infos)


def test_default_configuration_holds_the_unstable_equilibrium_near_it(nmpc, eq):
    # Measured: the front-slip soft limit (its Gauss-Newton term is zero below the limit and
    # only the plan's tail reaches it) leaves an RTI fixed point 0.085 m/s, 0.0044 rad and
    # 0.0017 rad/s off the equilibrium, unchanged from 4 s to 8 s; without it (or with the
    # paper's steering-rate weight) the loop converges to 1e-6. Bounds: twice that offset,
    # still a tenth of the hold criterion (0.1 rad, docs/robustness.md).
    x0 = eq.state + np.array([0.3, 0.03, -0.03, 0.0, 0.0])
    x, infos = closed_loop(nmpc, x0, 4.0)
    assert abs(x[0] - 20.0) < 0.2
    assert abs(x[1] + 0.43) < 0.01
    assert abs(x[2] - eq.yaw_rate_radps) < 0.005
    assert all(i.success for i in infos)


def test_unstable_equilibrium_diverges_without_control(eq):
    plant = SingleTrackPlant()
    s = eq.state + np.array([0.0, 0.01, 0.0, 0.0, 0.0])
    plant.reset(PlanarState(s[0], s[1], s[2], road_wheel_angle_rad=0.048 * s[3]))
    plant.apply(0.048 * s[3], s[4])
    diverged = False
    for _ in range(3000):
        try:
            plant.step(1)
        except StateError:
            diverged = True
            break
        if abs(plant.sideslip_rad() + 0.43) > 0.2:
            diverged = True
            break
    assert diverged


def test_converges_from_straight_line_start(nmpc, eq):
    x, infos = closed_loop(nmpc, [15.0, 0.0, 0.0, 0.0, 0.0], 8.0)
    assert abs(x[0] - 20.0) <= 0.2
    assert abs(x[1] + 0.43) <= 0.01
    assert abs(x[2] - eq.yaw_rate_radps) <= 0.01
    assert sum(not i.success for i in infos) == 0


def test_solve_info_is_reported(nmpc, eq):
    nmpc.reset(eq.state, REF)
    u, info = nmpc.step(eq.state)
    assert info.success and info.qp_status == "0"
    assert info.qp_iterations > 0
    # the compiled sample is one C call: its preparation is not timed apart
    assert info.preparation_ms >= 0 and info.feedback_ms > 0
    assert 0 < info.compiled_ms <= info.total_ms
    assert math.isfinite(info.cost)
    assert u.shape == (2,)


def test_failed_qp_is_counted_and_falls_back_to_shifted_plan(eq):
    c = RtiNmpc(NmpcSettings(qp_max_iterations=1, jit=False, horizon_steps=20,
                             shooting_intervals=20))
    c.reset(np.array([15.0, 0.0, 0.0, 0.0, 0.0]), REF)
    planned = c.predicted_inputs[0].copy()
    u, info = c.step(np.array([15.0, 0.0, 0.0, 0.0, 0.0]))
    assert not info.success and info.fallback
    assert c.failures == 1
    np.testing.assert_allclose(u, planned)  # the previous (shifted) plan, not the QP step
    assert np.all(np.isfinite(c.predicted_states))


def test_inputs_respect_rate_bounds(nmpc):
    x, infos = closed_loop(nmpc, [15.0, 0.0, 0.0, 0.0, 0.0], 1.0)
    s = nmpc.settings
    u = nmpc.predicted_inputs
    assert np.all(np.abs(u[:, 0]) <= s.max_steer_rate_radps + 1e-6)
    assert np.all(np.abs(u[:, 1]) <= s.max_throttle_rate_pctps + 1e-6)
    X = nmpc.predicted_states
    assert np.all(np.abs(X[:, 3]) <= s.max_steer_wheel_rad + 1e-6)
    assert np.all(X[1:-1, 4] >= s.min_stage_throttle_pct - 1e-6)


def test_rti_matches_converged_ipopt_at_steady_state(nmpc, eq):
    nmpc.reset(eq.state, REF)
    for _ in range(5):
        u_rti, _ = nmpc.step(eq.state)
    u_ip, _, _, _, ok = IpoptOcp(nmpc).solve(eq.state, REF)
    assert ok
    np.testing.assert_allclose(u_rti, u_ip, atol=1e-4)


@pytest.mark.parametrize("state,match", [
    ([math.nan, 0, 0, 0, 0], "not finite"),
    ([0.5, 0, 0, 0, 0], "standstill"),
    ([20, 1.6, 0, 0, 0], "pi/2"),
    ([20, 0, 0, 0], "5 entries"),
])
def test_bad_states_raise(nmpc, state, match):
    with pytest.raises(StateError, match=match):
        nmpc.reset(state, REF)


def test_bad_reference_raises(nmpc, eq):
    with pytest.raises(StateError):
        nmpc.set_reference(math.inf, 0.0)


@pytest.mark.parametrize("field,value", [("horizon_steps", 1), ("sample_time_s", 0.0),
                                         ("initiation_disturbance_filter_time_s", 0.001),
                                         ("initiation_time_s", -1.0),
                                         ("initiation_min_sideslip_rad", math.nan),
                                         ("weight_normalisation", "cubic"),
                                         ("max_steer_rate_radps", -1.0), ("horizon_steps", 2.5)])
def test_bad_settings(field, value):
    with pytest.raises(ConfigError, match=field):
        NmpcSettings(**{field: value})


def test_the_rate_change_of_a_friction_change_is_the_models_at_the_last_state(eq):
    # what the hand-over of the observer's disturbance (controllers/assisted.py) relies on:
    # f(x_prev; mu_new) - f(x_prev; mu) on [V', beta', r'], and nothing moved by asking
    nmpc = RtiNmpc(NmpcSettings(jit=False))
    x = np.array([eq.speed_mps, eq.sideslip_rad, eq.yaw_rate_radps, eq.steer_wheel_rad,
                  eq.throttle_pct])
    nmpc.reset(x, REF)
    assert not nmpc.friction_rate_change(0.8, 0.8).any()  # no previous state yet
    nmpc.step(x)
    f = ode_function_with_friction(nmpc.vehicle)
    expected = (np.asarray(f(x, np.zeros(2), [0.8, 0.7])) - np.asarray(
        f(x, np.zeros(2), nmpc.friction))).ravel()[:3]
    p = nmpc.parameters
    np.testing.assert_allclose(nmpc.friction_rate_change(0.8, 0.7), expected, rtol=0,
                               atol=1e-12)
    np.testing.assert_array_equal(nmpc.parameters, p)
    assert expected[2] != 0.0  # a saturated drift: the yaw moment follows mu


def _second_update(settings: NmpcSettings, sideslip_rad: float, resets: int = 1,
                   yaw_disturbance: float = 0.0) -> np.ndarray:
    """The disturbance after the observer's first update: reset at a slide of the given
    sideslip (reset `resets` times, with three samples before each later one), one sample
    (then the yaw channel's estimate set to `yaw_disturbance`), then a measurement off the
    prediction (the car over-rotating, r > 0)."""
    nmpc = RtiNmpc(settings)
    x = np.array([17.0, sideslip_rad, 0.6, -4.0, 30.0])
    for _ in range(resets - 1):
        nmpc.reset(x, (17.0, -0.3))
        for _ in range(3):
            nmpc.step(x)
    nmpc.reset(x, (17.0, -0.3))
    nmpc.step(x)
    nmpc.disturbance = [0.0, 0.0, yaw_disturbance]
    nmpc.step(nmpc.predicted_states[1] + np.array([0.01, -0.004, 0.01, 0.0, 0.0]))
    return nmpc.disturbance


HOLD_ONLY = dict(initiation_disturbance_filter_time_s=2.0)  # the default: the hold's 2 s
ON = dict(initiation_disturbance_filter_time_s=1.0)


@pytest.mark.parametrize("initiation_s,gain", [(2.0, 2.0), (0.02, 2.0), (0.01, 1.0)])
def test_in_the_initiations_slide_the_observer_learns_at_its_initiation_rate(initiation_s,
                                                                              gain):
    # 1 s instead of the hold's 2: the same update twice over, for initiation_time_s after reset
    # (the second sample is 0.01 s after it: inside 0.02, outside 0.01)
    fast = _second_update(NmpcSettings(**ON, initiation_time_s=initiation_s), -0.3)
    hold = _second_update(NmpcSettings(**HOLD_ONLY), -0.3)
    assert np.abs(hold).min() > 1e-4  # every channel learnt something
    np.testing.assert_array_equal(fast, gain * hold)


def test_before_the_slide_the_observer_learns_at_the_holds_rate():
    # abs(beta) below initiation_min_sideslip_rad: the wheel spin-up's transient, not a slide
    np.testing.assert_array_equal(_second_update(NmpcSettings(**ON), -0.05),
                                  _second_update(NmpcSettings(**HOLD_ONLY), -0.05))


def test_an_over_rotation_already_learnt_is_learnt_further_at_the_initiation_rate():
    start = np.array([0.0, 0.0, 0.5])  # the yaw estimate with the rotation (r > 0)
    fast = _second_update(NmpcSettings(**ON), -0.3, yaw_disturbance=0.5)
    hold = _second_update(NmpcSettings(**HOLD_ONLY), -0.3, yaw_disturbance=0.5)
    np.testing.assert_allclose(fast - start, 2.0 * (hold - start), rtol=1e-12, atol=0)


def test_an_under_rotation_is_learnt_at_the_holds_rate():
    # the yaw estimate against the rotation: the rear gripping longer than the model's
    # (CommonRoad's lag), which a quick observer would carry into the slide that follows
    np.testing.assert_array_equal(
        _second_update(NmpcSettings(**ON), -0.3, yaw_disturbance=-0.5),
        _second_update(NmpcSettings(**HOLD_ONLY), -0.3, yaw_disturbance=-0.5))


def test_every_reset_starts_a_new_initiation():
    fast = _second_update(NmpcSettings(**ON, initiation_time_s=0.02), -0.3, resets=2)
    hold = _second_update(NmpcSettings(**HOLD_ONLY), -0.3, resets=2)
    np.testing.assert_array_equal(fast, 2.0 * hold)


def test_the_initiation_is_never_slower_than_the_hold():
    # a hold quicker than the initiation's default (0.5 s < 1 s) keeps its own rate there
    quick = dict(disturbance_filter_time_s=0.5)
    np.testing.assert_array_equal(
        _second_update(NmpcSettings(**quick), -0.3),
        _second_update(NmpcSettings(**quick, initiation_disturbance_filter_time_s=0.5), -0.3))
