"""Issue 13: one controller configuration on plants it was not tuned on. paper-drift with
the defaults on every built-in non-MuJoCo plant (MuJoCo: test_drift_closed_loop.py)."""

from __future__ import annotations

import pytest

from drift_testbed.experiments.drift import run_drift
from drift_testbed.scenario import load

# Measured (drift-testbed matrix, README "Across plants"): single-track 0.000 / 0.000,
# double-track 0.016 / 0.005, CommonRoad 0.046 / 0.020 rad (paper-drift / -deep). Before
# the rear axle's load transfer in the model (controller.model.rear_axle_load_n),
# CommonRoad held paper-drift only to 0.071 rad in a 1.7 s throttle cycle (a strict xfail
# here): the model's rear lost side force to throttle twice as fast as the car's.


def _assert_passes(m, bound_rad: float = 0.05):
    """Issue 13's cell rule: one activation, no spin, hold within the bound, handed back."""
    assert m["activations"] == 1 and not m["spun_out"]
    assert m["hold_sideslip_rms_error_rad"] <= bound_rad
    assert m["deactivated_at_s"] is not None  # handed back to the driver
    assert m["nmpc"]["qp_failures"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["single-track", "double-track", "commonroad"])
def test_paper_drift_transfers_to_another_plant(plant):
    _assert_passes(run_drift(load("paper-drift", plant=plant)).metrics)


@pytest.mark.slow
def test_commonroad_holds_the_deep_drift():
    _assert_passes(run_drift(load("paper-drift-deep", plant="commonroad")).metrics)
