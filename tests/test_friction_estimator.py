"""The friction estimator (controller.friction, [estimator]): an EKF on [mu_f, mu_r] that
only learns an axle's mu while that axle's tyre is near saturation."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from controller.equilibrium import drift_equilibrium
from controller.errors import ConfigError
from controller.friction import (
    FrictionEstimator,
    FrictionEstimatorSettings,
    LateralFrictionEstimator,
    make_friction_estimator,
)
from controller.model import NU
from controller.nmpc import NmpcSettings
from controller.ocp import interval_step_function
from controller.supervisor import SupervisorSettings
from controller.vehicle import VehicleParams
from drift_testbed.controllers.assisted import AssistedDriftController
from drift_testbed.runs.drift import run_drift
from drift_testbed.scenario import load

VP = VehicleParams()
TS = 0.01


def _estimate(x0, true_mu, samples, noise=None, seed=0):
    """Run the estimator on the controller's own model with axle frictions true_mu, from
    x0 with the commands held; measurement noise std [V, beta, r] if given."""
    rng = np.random.default_rng(seed)
    est = FrictionEstimator(FrictionEstimatorSettings(friction_adaptation=True, method="ekf"),
                            VP, TS)
    step = interval_step_function(VP, 1)
    truth = ca.DM([0.0, 0.0, 0.0, *true_mu, 0.0])
    x = np.array(x0, dtype=float)
    history = []
    for _ in range(samples):
        y = x[:3] + (0.0 if noise is None else rng.normal(0.0, noise))
        history.append(est.update(y))
        est.hold(y, x[3], x[4])
        x = np.asarray(step(ca.DM(x), ca.DM.zeros(NU), truth, TS)).ravel()
    return np.array(history)


def test_a_sliding_rear_axle_reveals_its_friction():
    # drifting (rear saturated, front at half its saturation slip): the rear's mu is learnt
    # from beta and r, the front's stays at the prior because its tyre says nothing about mu
    eq = drift_equilibrium(20.0, -0.43)
    mu = _estimate(eq.state, (1.0, 0.8), 20, noise=np.array([0.02, 0.004, 0.01]))
    assert abs(mu[-1, 1] - 0.8) < 0.03  # measured 0.80 +- 0.01 (noise at the EKF's own R)
    np.testing.assert_array_equal(mu[:, 0], VP.friction_coefficient)


def test_normal_driving_leaves_the_prior_alone():
    # straight at 15 m/s, part throttle: no tyre near its limit, nothing to learn
    mu = _estimate([15.0, 0.0, 0.0, 0.0, 10.0], (0.6, 0.6), 100)
    np.testing.assert_array_equal(mu, VP.friction_coefficient)


@pytest.mark.parametrize("field, value", [("prior_std", 0.0), ("saturation_gate", 1.5),
                                          ("min_friction", 2.5)])
def test_bad_estimator_settings_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        FrictionEstimatorSettings(**{field: value})


# ------------------------------------------------------------- the lateral estimator
def _lateral(samples, state, true_mu, start_mu=None, noise_rad=0.0, seed=0, **settings):
    """Feed the lateral estimator a car held at `state` on a road of friction true_mu: each
    sample's measurement is the true model's one-sample prediction from that state (plus
    beta noise); returns the estimates."""
    rng = np.random.default_rng(seed)
    s = FrictionEstimatorSettings(friction_adaptation=True, method="lateral", **settings)
    est = make_friction_estimator(s, VP, TS)
    assert isinstance(est, LateralFrictionEstimator)
    if start_mu is not None:
        est.mu = start_mu
    step = interval_step_function(VP, 1)
    x = np.array(state, dtype=float)
    y = np.asarray(step(ca.DM(x), ca.DM.zeros(NU), ca.DM([0, 0, 0, true_mu, true_mu, 0]),
                        TS)).ravel()[:3]
    out = []
    noise = 0.0  # on beta: the previous measurement, held, carries the previous draw
    for _ in range(samples):
        est.hold(x[:3] + [0.0, noise, 0.0], x[3], x[4])
        noise = rng.normal(0.0, noise_rad) if noise_rad else 0.0
        out.append(est.update(y + [0.0, noise, 0.0])[0])
    return np.array(out)


@pytest.mark.parametrize("true_mu, start_mu", [(0.7, 1.0), (0.6, 1.0), (1.2, 1.0), (1.0, 0.7)])
def test_the_lateral_estimate_finds_the_road_friction_in_a_drift(true_mu, start_mu):
    # a drift of the true road (its equilibrium at 17 m/s, -0.30 rad: both axles at their
    # limit); the estimate starts at the other friction, as after a step of the road
    vp = dataclasses.replace(VP, friction_coefficient=true_mu)
    eq = drift_equilibrium(17.0, -0.30, vp)
    mu = _lateral(400, eq.state, true_mu, start_mu)
    if true_mu < start_mu:
        # falling (time constant 0.3 s, 2 /s): measured 1.0 -> 0.7 / 0.6: 0.751 / 0.667 at
        # 0.5 s, 0.709 / 0.611 at 1 s, no overshoot
        assert abs(mu[99] - true_mu) < 0.015
        assert mu.min() > true_mu - 0.005
    else:
        # rising (1 s, 0.5 /s): measured 0.7 -> 1.0 / 1.0 -> 1.2: error 0.043 / 0.028 after
        # 2 s, 0.016 / 0.010 after 3 s, monotone
        assert abs(mu[199] - true_mu) < 0.05
        assert np.all(np.diff(mu) >= -1e-9)
    assert abs(mu[299] - true_mu) < 0.02
    assert abs(mu[-1] - true_mu) < 0.01


def test_the_lateral_estimate_under_sensor_noise():
    # beta noise 0.01 rad (the Monte-Carlo's upper end): the error rate is a difference of
    # noisy samples, which the smoothing sums to a telescoping series; error and
    # sensitivity are smoothed apart, else their correlated noise biases the estimate
    # (0.62 instead of 0.70). What noise is left, the quicker fall turns into a low bias,
    # the safe side (measured over the last 2 s, seeds 0-2: mean -0.035..-0.045, worst
    # -0.059; without noise 0)
    vp = dataclasses.replace(VP, friction_coefficient=0.7)
    eq = drift_equilibrium(17.0, -0.30, vp)
    for seed in range(3):
        mu = _lateral(500, eq.state, 0.7, 1.0, noise_rad=0.01, seed=seed)
        assert -0.06 < np.mean(mu[300:] - 0.7) < 0.0
        assert np.abs(mu[300:] - 0.7).max() < 0.08


@pytest.mark.parametrize("state", [[15.0, 0.0, 0.0, 0.0, 10.0],  # straight, part throttle
                                   [17.0, -0.03, 0.45, 1.5, 100.0]])  # the spin-up: no slide
def test_no_slide_no_learning(state):
    # straight driving says nothing about mu; the second of full throttle before the rear
    # lets go (beta small, the model's rear saturated by the drive force) is where the EKF
    # read wheel spin as friction: the sideslip gate keeps it out
    mu = _lateral(200, state, 0.6)
    np.testing.assert_array_equal(mu, VP.friction_coefficient)


def test_a_building_slide_is_not_read_as_friction():
    # beta moving at 0.6 rad/s (an initiation or a catch): the model's forces are wrong for
    # other reasons there, the steadiness gate keeps the estimate put
    s = FrictionEstimatorSettings(method="lateral")
    est = make_friction_estimator(s, VP, TS)
    x = np.array([17.0, -0.03, 0.9, -2.0, 30.0])
    mus = []
    for k in range(60):
        y = x[:3] + [0.0, -0.006 * k, 0.0]  # beta from -0.03 rad at -0.6 rad/s
        est.hold(y, x[3], x[4])
        mus.append(est.update(y + [0.0, -0.006, 0.0])[0])
    np.testing.assert_array_equal(mus, VP.friction_coefficient)


def test_the_car_own_acceleration_is_a_floor():
    # 0.9 g of lateral acceleration (V r = 17 m/s x 0.519 rad/s, steady): whatever the
    # estimate was, mu >= 0.9 / 1.1 = 0.82 once the 0.5 s smoothing has seen it
    est = make_friction_estimator(FrictionEstimatorSettings(), VP, TS)
    est.mu = 0.3
    y = np.array([17.0, -0.02, 0.9 * VP.gravity_mps2 / 17.0])
    for _ in range(300):
        est.hold(y, 0.0, 20.0)
        mu = est.update(y)[0]
    assert mu == pytest.approx(0.9 / 1.1, abs=0.005)


@pytest.mark.parametrize("estimate, used", [(1.03, 1.0), (0.95, 1.0), (0.92, 0.96), (0.88, 0.88),
                                             (0.6, 0.6), (1.1, 1.08), (1.2, 1.2)])
def test_the_model_keeps_table_one_until_the_road_is_evidently_different(estimate, used):
    # the dead band (0.06, identity from 0.12 on, linear between): a dry road's wandering
    # effective friction (MuJoCo 0.95-1.03) leaves the model at Table I's 1.0
    est = make_friction_estimator(FrictionEstimatorSettings(), VP, TS)
    est.mu = estimate
    np.testing.assert_allclose(est.theta, [used, used], atol=1e-12)


@pytest.mark.parametrize("field, value", [("method", "mhe"), ("lateral_time_constant_s", 0.0),
                                          ("lateral_gate_g", 3.0),
                                          ("lateral_max_rate_per_s", -1.0)])
def test_bad_lateral_settings_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        FrictionEstimatorSettings(**{field: value})


# ------------------------------------------------------------- closed loop, road changes
def _road_change(scenario: str, plant: str):
    """run_drift with the defaults (the lateral estimate on); (metrics, time, the rear
    friction the prediction model used)."""
    res = run_drift(load(scenario, plant=plant))
    col = res.recorder.column
    return res.metrics, col("time_s"), col("friction_rear")


def _assert_holds(m, bound_rad=0.05):
    assert not m["spun_out"] and m["deactivated_at_s"] is not None
    assert m["hold_sideslip_rms_error_rad"] <= bound_rad


@pytest.mark.slow
def test_single_track_learns_a_friction_drop_mid_drift():
    # paper-drift-friction-drop: mu x 0.7 at 18 s, the controller is not told. On its own
    # model the estimate is within 0.05 of the road 0.9 s after the step and exactly on it
    # from 20.5 s (measured 0.700 over 20.5-30 s), and the hold stays tight (0.008 rad;
    # without the estimate 0.018)
    m, t, mu = _road_change("paper-drift-friction-drop", "single-track")
    _assert_holds(m, 0.02)
    assert abs(mu[np.searchsorted(t, 17.9)] - 1.0) < 0.02  # before the step: the road's 1.0
    assert np.abs(mu[(t >= 20.5) & (t <= 30.0)] - 0.7).max() < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["double-track", "commonroad", "mujoco"])
def test_a_wet_road_is_learnt_on_the_wheel_spin_plants(plant):
    # paper-drift-wet (mu x 0.6 from the start): within 3 s of activation the estimate is
    # within 0.1 of the road on every plant (measured at 8-30 s: double-track 0.53-0.58,
    # CommonRoad 0.60-0.68, MuJoCo 0.61-0.64; an effective friction, so not exactly 0.6),
    # and the drift holds (0.032 / 0.053 / 0.031 rad; without the estimate 0.069 / 0.106 /
    # 0.040, docs/results/road-changes.md)
    m, t, mu = _road_change("paper-drift-wet", plant)
    _assert_holds(m, 0.06)
    held = mu[(t >= 8.0) & (t <= 30.0)]
    assert np.abs(held - 0.6).max() < 0.1


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "paper-drift-friction-rise (mu x 1.2 at 18 s) on MuJoCo, the lateral estimate on: it "
    "follows (1.03 -> 1.2 in 2 s, then on to 1.35 as the drift is lost) but on the "
    "grippier road the car has no power drift at the request (beta_ref -0.35 rad at 17 "
    "m/s, open differential): the throttle sits at 100 % from 21 s, V falls to 11.9 m/s "
    "and beta to -0.08 rad (hold 0.092 rad; without the estimate 0.084, the same loss); "
    "main 269c612, docs/results/road-changes.md"))
def test_mujoco_holds_a_friction_rise():
    m, _, _ = _road_change("paper-drift-friction-rise", "mujoco")
    _assert_holds(m)


@pytest.mark.slow
def test_the_observer_hands_over_the_error_the_estimate_explains():
    # paper-drift-wet (mu x 0.6) on the single-track car: the disturbance observer learns
    # the friction error through the initiation, while the estimate's gates are shut; once
    # the estimate learns it too, the part it explains leaves the disturbance. Measured:
    # hold 0.007 rad, the first request settled in 1.55 s; without the hand-over
    # (estimator.hand_over_disturbance = false) 0.028 rad and 3.70 s: the error counted
    # twice until the observer unlearnt it
    m, _, _ = _road_change("paper-drift-wet", "single-track")
    _assert_holds(m, 0.015)
    assert m["responses"]["requests"][0]["settling_time_s"] <= 3.0


class _ToldEstimate:
    """A friction estimate that reports what the test sets (learning, mu)."""

    learning = False
    mu = (1.0, 1.0)


def _drifting_controller():
    """The assisted controller one NMPC sample into the drift equilibrium, its friction
    estimate replaced by a _ToldEstimate."""
    ctrl = AssistedDriftController(VehicleParams(), NmpcSettings(jit=False),
                                   SupervisorSettings())
    ctrl.friction = _ToldEstimate()
    eq = drift_equilibrium(17.0, -0.3)
    x = np.array([eq.speed_mps, eq.sideslip_rad, eq.yaw_rate_radps, eq.steer_wheel_rad,
                  eq.throttle_pct])
    ctrl.nmpc.reset(x, (17.0, -0.3))
    ctrl.nmpc.step(x)
    return ctrl


def _estimate_moves(ctrl, mu, learning=True):
    ctrl.friction.learning = learning
    ctrl._hand_over_disturbance(mu)
    ctrl.nmpc.set_friction(*mu)


@pytest.mark.parametrize("learnt, left", [(2.0, 1.0), (0.5, 0.0)])
def test_the_observer_hands_over_what_it_learnt_while_the_estimate_stood_still(learnt, left):
    # the observer learnt `learnt` x what a fall to mu 0.9 explains, while the estimate's
    # gates were shut; the estimate then falls to 0.9: that part leaves the disturbance,
    # never more than the observer had (it does not cross 0)
    ctrl = _drifting_controller()
    delta = ctrl.nmpc.friction_rate_change(0.9, 0.9)
    assert np.abs(delta).max() > 0.1
    ctrl.nmpc.disturbance = learnt * delta
    _estimate_moves(ctrl, (1.0, 1.0), learning=False)  # standing still
    _estimate_moves(ctrl, (0.9, 0.9))
    np.testing.assert_allclose(ctrl.nmpc.disturbance, left * delta, rtol=0, atol=1e-12)


def test_what_both_learn_at_once_stays_with_the_observer():
    # a friction step mid-drift: the estimate was learning (or still) with nothing in the
    # disturbance; what the observer then learns alongside it is not taken away
    ctrl = _drifting_controller()
    delta = ctrl.nmpc.friction_rate_change(0.9, 0.9)
    _estimate_moves(ctrl, (1.0, 1.0), learning=False)  # budget: the disturbance, 0
    ctrl.nmpc.disturbance = delta
    _estimate_moves(ctrl, (0.95, 0.95))
    _estimate_moves(ctrl, (0.9, 0.9))
    np.testing.assert_array_equal(ctrl.nmpc.disturbance, delta)
