"""Issue 13: one controller configuration on plants it was not tuned on. paper-drift with
the defaults on every built-in non-MuJoCo plant (MuJoCo: test_drift_closed_loop.py)."""

from __future__ import annotations

import pytest

from drift_testbed.experiments.drift import run_drift
from drift_testbed.scenario import load

# Measured (drift-testbed matrix, README "Across plants", traced 2026-12-21): under the
# full-throttle step CommonRoad's rear keeps 0.6 F_z of side force for ~1 s (|F| = 1.09
# F_z with the load transfer), where the model's friction circle leaves 0.14 mu F_z; the
# car accelerates instead of rotating, the observer's yaw correction reaches -3.5 rad/s^2,
# then the rear wheels spin up (slip ratio 0.18 -> 0.58 in 0.8 s) and the rear lets go;
# the model, in which a small lift gives the rear its side force back at once, plans a
# slow lift and counter-steer: beta -0.1 -> -0.8 rad in 0.9 s, spun out, 0 QP failures.
COMMONROAD = ("CommonRoad single-track drift model: its rear grips ~1 s longer than the "
              "model predicts under full throttle (yaw correction -3.5 rad/s^2), then "
              "lets go as the wheels spin up; the model expects a lift to restore grip at "
              "once, the catch comes late and the car spins (0 QP failures)")


@pytest.mark.slow
@pytest.mark.parametrize("plant", [
    "single-track", "double-track",
    pytest.param("commonroad", marks=pytest.mark.xfail(strict=True, reason=COMMONROAD))])
def test_paper_drift_transfers_to_another_plant(plant):
    m = run_drift(load("paper-drift", plant=plant)).metrics
    assert m["activations"] == 1 and not m["spun_out"]
    # measured: single-track 0.000, double-track 0.011 rad; 0.05 is the MuJoCo tests' bound
    assert m["hold_sideslip_rms_error_rad"] <= 0.05
    assert m["deactivated_at_s"] is not None  # handed back to the driver
    assert m["nmpc"]["qp_failures"] == 0
