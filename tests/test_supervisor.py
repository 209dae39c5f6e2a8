"""Supervisor state machine (paper Sec. III-A) and by-wire mapping."""

import math

import numpy as np
import pytest

from controller.errors import ConfigError
from controller.supervisor import (
    Mode,
    Supervisor,
    SupervisorSettings,
    blend,
    max_steady_lateral_accel,
    max_steady_yaw_rate,
)
from controller.vehicle import VehicleParams

VP = VehicleParams()


def test_rss_max_formula():
    # no rear force: the rear axle can give mu Fzr laterally -> (a+b)/(a m) mu Fzr > mu g
    assert max_steady_lateral_accel(VP, 0.0) == pytest.approx(9.81)
    fx = 6000.0
    rear = VP.wheelbase_m / (VP.cog_to_front_axle_m * VP.mass_kg) * math.sqrt(
        VP.static_rear_axle_load_n**2 - fx**2)
    assert max_steady_lateral_accel(VP, fx) == pytest.approx(min(9.81, rear), rel=1e-3)
    assert max_steady_yaw_rate(VP, 20.0, -0.3, fx) == pytest.approx(
        min(9.81, rear) / (20 * math.cos(-0.3)), rel=1e-3)
    # a motor that out-pulls the tyres leaves a small but finite capacity (never NaN)
    assert 0 < max_steady_lateral_accel(VP, 3e4) < 2.0


def drive(sup, t, v=20.0, beta=0.0, r=0.0, steer=0.0, thr=0.0):
    return sup.update(t, v, beta, r, steer, thr)


PAPER_STEP = SupervisorSettings(sideslip_ref_rate_radps=0.0)  # the paper: beta_ref = k delta_d


def test_activation_needs_full_throttle_and_high_yaw_rate():
    sup = Supervisor(PAPER_STEP)
    assert drive(sup, 0.0, r=0.6, steer=2.0, thr=60.0).mode is Mode.DRIVER  # no full throttle
    assert drive(sup, 0.01, r=0.0, steer=0.0, thr=100.0).mode is Mode.DRIVER  # straight line
    d = drive(sup, 0.02, v=19.5, r=0.45, steer=2.0, thr=100.0)
    assert d.mode is Mode.ACTIVE and d.just_activated
    assert d.speed_ref_mps == 19.5
    assert d.sideslip_ref_rad == pytest.approx(-0.4)
    assert d.driver_weight == 0.0


def test_right_hand_drift_is_mirrored():
    sup = Supervisor(PAPER_STEP)
    d = drive(sup, 0.0, r=-0.45, steer=-2.0, thr=100.0)
    assert d.mode is Mode.ACTIVE
    assert d.sideslip_ref_rad == pytest.approx(0.4)


def test_speed_reference_frozen_and_sideslip_follows_wheel():
    sup = Supervisor(PAPER_STEP)
    drive(sup, 0.0, v=20.0, r=0.5, steer=2.0, thr=100.0)
    d = drive(sup, 1.0, v=23.0, r=0.5, steer=2.5, thr=100.0)
    assert d.speed_ref_mps == 20.0
    assert d.sideslip_ref_rad == pytest.approx(-0.5)


def test_deactivation_after_dwell_then_linear_handover():
    s = SupervisorSettings(deactivation_dwell_s=1.0, handover_time_s=0.5)
    sup = Supervisor(s)
    drive(sup, 0.0, r=0.5, steer=2.0, thr=100.0)
    # calm but sideslip still large: stays active
    assert drive(sup, 1.0, beta=-0.1).mode is Mode.ACTIVE
    t = 2.0
    assert drive(sup, t, beta=0.01).mode is Mode.ACTIVE  # calm starts here
    assert drive(sup, t + 0.5, beta=0.0).mode is Mode.ACTIVE
    d = drive(sup, t + 1.0, beta=0.0)
    assert d.mode is Mode.HANDOVER and d.just_deactivated
    assert drive(sup, t + 1.25).driver_weight == pytest.approx(0.5)
    d = drive(sup, t + 1.5)
    assert d.mode is Mode.DRIVER and d.driver_weight == 1.0
    assert math.isnan(d.speed_ref_mps)


def test_calm_interrupted_restarts_dwell():
    sup = Supervisor(SupervisorSettings(deactivation_dwell_s=1.0))
    drive(sup, 0.0, r=0.5, steer=2.0, thr=100.0)
    drive(sup, 1.0)
    drive(sup, 1.6, steer=0.5)  # driver steers again
    assert drive(sup, 2.1).mode is Mode.ACTIVE
    assert drive(sup, 3.1).mode is Mode.HANDOVER


def test_abort_returns_to_driver():
    sup = Supervisor()
    drive(sup, 0.0, r=0.5, steer=2.0, thr=100.0)
    sup.abort()
    assert drive(sup, 0.01, r=0.0, thr=50.0).mode is Mode.DRIVER


def test_sideslip_reference_starts_at_the_measured_sideslip_and_is_rate_limited():
    # the default governor: beta_ref starts where the car is at activation and moves to
    # k delta_d at sideslip_ref_rate_radps, both ways, instead of the paper's step
    sup = Supervisor(SupervisorSettings(sideslip_ref_rate_radps=1.0))
    d = drive(sup, 0.0, beta=-0.05, r=0.5, steer=2.0, thr=100.0)
    assert d.just_activated and d.sideslip_ref_rad == pytest.approx(-0.05)
    refs = [drive(sup, 0.01 * k, beta=-0.1, r=0.5, steer=2.0, thr=100.0).sideslip_ref_rad
            for k in range(1, 61)]
    assert np.diff(refs) == pytest.approx(np.r_[np.full(34, -0.01), np.zeros(25)], abs=1e-9)
    assert refs[-1] == pytest.approx(-0.4)  # reached k delta_d after 0.35 s, stays there
    up = drive(sup, 0.61, beta=-0.4, r=0.5, steer=1.0, thr=100.0).sideslip_ref_rad
    assert up == pytest.approx(-0.39)  # a smaller wheel angle: back at the same rate


def test_sideslip_reference_governor_restarts_after_an_abort():
    sup = Supervisor(SupervisorSettings(sideslip_ref_rate_radps=1.0))
    drive(sup, 0.0, beta=0.0, r=0.5, steer=2.0, thr=100.0)
    drive(sup, 0.2, beta=-0.2, r=0.5, steer=2.0, thr=100.0)
    sup.abort()
    d = drive(sup, 0.3, beta=-0.25, r=0.5, steer=2.0, thr=100.0)
    assert d.just_activated and d.sideslip_ref_rad == pytest.approx(-0.25)


def test_blend():
    assert blend(1.0, 3.0, 1.0) == 1.0
    assert blend(1.0, 3.0, 0.0) == 3.0
    assert blend(1.0, 3.0, 0.25) == pytest.approx(2.5)


@pytest.mark.parametrize("field,value", [("activation_lambda", 1.5), ("full_throttle_pct", 0.0),
                                         ("deactivation_dwell_s", -1.0), ("handover_time_s", -1.0),
                                         ("sideslip_ref_rate_radps", -0.5),
                                         ("deactivation_grip_sideslip_rad", -0.01)])
def test_bad_settings(field, value):
    with pytest.raises(ConfigError, match=field):
        SupervisorSettings(**{field: value})


def test_noisy_sideslip_still_releases_but_real_sideslip_does_not():
    rng = np.random.default_rng(0)
    for true_beta, released in ((0.0, True), (0.05, False)):
        sup = Supervisor()
        drive(sup, 0.0, r=0.5, steer=2.0, thr=100.0)
        modes = []
        for k in range(1, 301):  # 3 s at 100 Hz, driver calm, beta noise 0.012 rad
            beta = true_beta + rng.normal(0.0, 0.012)
            modes.append(drive(sup, 0.01 * k, beta=beta).mode)
        assert (Mode.HANDOVER in modes or Mode.DRIVER in modes) is released


def _released_in_3_s(beta: float, r: float, **settings) -> bool:
    sup = Supervisor(SupervisorSettings(**settings))
    drive(sup, 0.0, r=0.5, steer=2.0, thr=100.0)
    return any(drive(sup, 0.01 * k, beta=beta, r=r).mode is not Mode.ACTIVE
               for k in range(1, 301))  # 3 s at 100 Hz, the driver's wheel centred, pedal up


@pytest.mark.parametrize("beta,r", [(0.03, 0.55), (-0.03, -0.55), (0.05, 0.3)])
def test_a_car_turning_on_its_grip_is_handed_back(beta, r):
    # sideslip with the turn's sign is a grip turn (the rear slips less than in a drift,
    # whose sideslip is against the turn): the legacy-tyre MuJoCo car circled there at
    # beta +0.025 rad with the wheel centred, never within the 0.02 rad of a straight line
    assert _released_in_3_s(beta, r)


@pytest.mark.parametrize("beta,r", [(-0.03, 0.55), (0.03, -0.55), (0.06, 0.55)])
def test_a_slide_or_a_wide_grip_turn_is_not(beta, r):
    assert not _released_in_3_s(beta, r)


def test_without_the_grip_turn_only_a_straight_line_is_handed_back():
    assert not _released_in_3_s(0.03, 0.55, deactivation_grip_sideslip_rad=0.0)
    assert _released_in_3_s(0.01, 0.55, deactivation_grip_sideslip_rad=0.0)
