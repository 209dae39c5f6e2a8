"""The friction estimator (controller.friction, [estimator]): an EKF on [mu_f, mu_r] that
only learns an axle's mu while that axle's tyre is near saturation."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from controller.equilibrium import drift_equilibrium
from controller.errors import ConfigError
from controller.friction import FrictionEstimator, FrictionEstimatorSettings
from controller.model import NU
from controller.ocp import interval_step_function
from controller.vehicle import VehicleParams

VP = VehicleParams()
TS = 0.01


def _estimate(x0, true_mu, samples, noise=None, seed=0):
    """Run the estimator on the controller's own model with axle frictions true_mu, from
    x0 with the commands held; measurement noise std [V, beta, r] if given."""
    rng = np.random.default_rng(seed)
    est = FrictionEstimator(FrictionEstimatorSettings(friction_adaptation=True), VP, TS)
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
