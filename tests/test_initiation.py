"""The initiation: at the full-throttle step the car rotates into the drift it was asked
for, and not past it, also on a car whose rear lets go faster than the model's.

The car: the double-track plant as Monte-Carlo draw 25 of `score` (seed 1) made it, a
little less grip at the rear than the model assumes (rear mu 0.84), 6 % lighter, 8 %
more yaw inertia, 9 % less torque, 16 ms of latency; the sensors' noise left out. With
the paper's cost the plan sees the rotation only once the sideslip arrives: beta swings
0.19 rad past the request (-0.30) before the counter-steer catches it; the yaw-rate
soft limit (controller.ocp.yaw_rate_excess) counter-steers as the yaw rate builds.
"""

import pytest

from drift_testbed.runs.drift import run_drift
from drift_testbed.scenario import load

DRAW = ["plant.friction_scale=0.893", "plant.rear_friction_scale=0.945",
        "plant.front_friction_scale=0.987", "plant.mass_scale=0.944",
        "plant.yaw_inertia_scale=1.082", "plant.cog_shift_m=0.032",
        "plant.motor_torque_scale=0.913", "plant.latency_s=0.016",
        "plant.cog_height_m=0.564", "plant.steering_bandwidth_hz=14.7",
        "plant.steering_delay_s=0.012",
        "duration_s=9.0"]  # activation at 5 s, the first scored window 7-9 s


def _first_request(car: list[str], *overrides: str) -> dict:
    """The first request's response of paper-drift on the double-track car `car`."""
    m = run_drift(load("paper-drift", [*car, *overrides], plant="double-track")).metrics
    assert m["activated_at_s"] == pytest.approx(5.0, abs=0.05) and not m["spun_out"]
    return m["responses"]["requests"][0]


@pytest.mark.xdist_group("initiation")
def test_the_yaw_rate_limit_keeps_the_initiation_within_the_drivers_tolerance():
    first = _first_request(DRAW)
    assert first["sideslip_overshoot_rad"] <= 0.1  # drift-v1's sideslip_overshoot_max_rad
    assert first["settling_time_s"] is not None and first["settling_time_s"] <= 3.0


@pytest.mark.xdist_group("initiation")
def test_without_it_the_same_car_over_rotates():
    first = _first_request(DRAW, "nmpc.weight_yaw_rate=0")
    assert first["sideslip_overshoot_rad"] > 0.15  # measured 0.19 rad


# A slippery road the model does not know (mu x 0.75, nothing else changed): the car
# rotates faster than the plan predicts from the first sample of the slide, and the
# friction estimate waits for a quasi-steady slide. The observer's initiation rate
# (nmpc.initiation_disturbance_filter_time_s, available, off by default) at 1 s instead of
# the hold's 2 s learns the over-rotation in time: measured 0.058 rad past the request,
# settled in 0.94 s; with the default 0.086 rad, 1.47 s.
SLIPPERY = ["plant.friction_scale=0.75", "duration_s=9.0"]


@pytest.mark.xdist_group("initiation")
def test_on_a_slippery_road_the_initiation_observer_catches_the_over_rotation():
    quick = _first_request(SLIPPERY, "nmpc.initiation_disturbance_filter_time_s=1.0")
    assert quick["sideslip_overshoot_rad"] <= 0.07


@pytest.mark.xdist_group("initiation")
def test_with_the_holds_observer_rate_the_same_car_swings_further_past_the_request():
    assert _first_request(SLIPPERY)["sideslip_overshoot_rad"] > 0.075
