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


# at 16 m/s on mu 0.9 the grip's yaw rate mu g / V is 0.552 rad/s; the limit at 1.3 x it
@pytest.mark.parametrize("yaw_rate, expected", [(0.6, 0.0), (-0.7, 0.0), (0.9, 0.9 - 1.3 * 0.552),
                                                (-1.2, 1.2 - 1.3 * 0.552)])
def test_yaw_rate_soft_limit_costs_only_beyond_the_grips_yaw_rate(yaw_rate, expected):
    vp = VehicleParams()
    p = nominal_parameters(vp)
    p[3] = p[4] = 0.9  # both axles' friction estimate
    xi = ca.DM([16.0, -0.2, yaw_rate, 0.0, 30.0])
    h = residual(xi, ca.DM.zeros(2), ca.DM([16.0, -0.2]), ca.DM(p), vp, 0.8, 1.0, 1.3)
    assert float(h[7]) == pytest.approx(expected, abs=2e-3)  # 0.552 is mu g / V rounded
