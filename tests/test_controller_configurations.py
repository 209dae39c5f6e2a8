"""The two controller configurations: this project's default and "paper" (the
paper's structure), and how a scenario picks and overrides them."""

from __future__ import annotations

import casadi as ca
import pytest

from controller.nmpc import NmpcSettings
from controller.ocp import nominal_parameters, residual
from controller.paper import PAPER_SETTINGS
from controller.supervisor import SupervisorSettings
from controller.vehicle import VehicleParams
from drift_testbed.scenario import load


def test_paper_controller_applies_the_papers_structure():
    sc = load("paper-drift", controller="paper")
    for section, values in PAPER_SETTINGS.items():
        settings = getattr(sc, section)
        for field, value in values.items():
            assert getattr(settings, field) == value, f"{section}.{field}"
    # the default controller keeps this project's configuration
    default = load("paper-drift")
    assert default.nmpc == NmpcSettings() and default.supervisor == SupervisorSettings()
    assert default.vehicle == VehicleParams()
    assert sc.vehicle.sliding_friction_ratio == 1.0  # eq. (2)
    assert default.vehicle.sliding_friction_ratio < 1.0
    assert default.nmpc.disturbance_observer and not sc.nmpc.disturbance_observer


def test_a_scenarios_own_values_override_the_controllers_defaults():
    sc = load("paper-drift", ["nmpc.weight_front_slip=10.0",
                              "supervisor.sideslip_ref_rate_radps=0.5"], controller="paper")
    assert sc.nmpc.weight_front_slip == 10.0
    assert sc.supervisor.sideslip_ref_rate_radps == 0.5
    assert sc.nmpc.disturbance_observer is False  # the rest of the paper's values stay


def _sideslip_rate_excess(beta_rate_target: float, limit: float) -> float:
    """The sideslip-rate residual at a state whose d beta / dt is made beta_rate_target
    by the disturbance on beta' (p[1]), everything else at rest."""
    vp = VehicleParams()
    xi = ca.DM([15.0, 0.0, 0.0, 0.0, 0.0])
    u, ref = ca.DM.zeros(2), ca.DM([15.0, 0.0])
    p = nominal_parameters(vp)
    p[1] = beta_rate_target
    h = residual(xi, u, ref, ca.DM(p), vp, 0.8, limit, 1.3)
    return float(h[5])


@pytest.mark.parametrize("rate, expected", [(0.5, 0.0), (-0.9, 0.0), (1.3, 0.3), (-1.6, 0.6)])
def test_sideslip_rate_soft_limit_costs_only_beyond_its_limit(rate, expected):
    assert _sideslip_rate_excess(rate, 1.0) == pytest.approx(expected, abs=1e-9)


def _yaw_rate_excess(yaw_rate: float, mu_estimate: float) -> float:
    vp = VehicleParams()  # nominal friction 1.0
    p = nominal_parameters(vp)
    p[3] = p[4] = mu_estimate  # both axles' friction estimate
    xi = ca.DM([16.0, -0.2, yaw_rate, 0.0, 30.0])
    h = residual(xi, ca.DM.zeros(2), ca.DM([16.0, -0.2]), ca.DM(p), vp, 0.8, 1.0, 1.3)
    return float(h[7])


G = 9.81  # VehicleParams().gravity_mps2


# the limit starts at 1.3 x mu g / V (16 m/s), mu the estimate but never below nominal
@pytest.mark.parametrize("yaw_rate, mu, expected", [
    (0.85, 1.1, 0.0), (-0.85, 1.1, 0.0),
    (1.0, 1.1, 1.0 - 1.3 * 1.1 * G / 16), (-1.2, 1.1, 1.2 - 1.3 * 1.1 * G / 16),
    (0.78, 0.8, 0.0),  # a low estimate does not lower the bound below nominal
    (0.9, 0.8, 0.9 - 1.3 * 1.0 * G / 16)])
def test_yaw_rate_soft_limit_costs_only_beyond_the_grips_yaw_rate(yaw_rate, mu, expected):
    assert _yaw_rate_excess(yaw_rate, mu) == pytest.approx(expected, abs=1e-3)
